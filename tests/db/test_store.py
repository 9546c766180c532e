from __future__ import annotations

import numpy as np

from db import Database
from db.store import find_drives, load_drives, pack_samples, save_drive, unpack_samples
from workers.human.drive import COLUMNS, Drive


def _drive(driver: str, round_: int, n: int = 50, practice: bool = False) -> Drive:
    rng = np.random.default_rng(round_)
    samples = {c: rng.normal(size=n) for c in COLUMNS}
    samples["t_s"] = np.arange(n) / 10.0
    samples["s_m"] = np.linspace(0, 100, n)
    return Drive("paper", "paper17", driver, "synthetic", round_, samples, practice=practice)


def test_samples_roundtrip_exactly() -> None:
    d = _drive("a", 1)
    back = unpack_samples(pack_samples(d.samples))
    for c in COLUMNS:
        np.testing.assert_array_equal(back[c], d.samples[c])


def test_drives_are_queryable_and_load_back(db: Database) -> None:
    with db.write() as s:
        for r in (1, 2, 3):
            save_drive(s, _drive("alice", r, practice=r == 1), length_m=4700.0)
        save_drive(s, _drive("bob", 1), length_m=4700.0)
    with db.read() as s:
        alice = find_drives(s, driver="alice")
        assert [d.round for d in alice] == [2, 3]
        assert len(find_drives(s, driver="alice", include_practice=True)) == 3
        assert len(find_drives(s, source="synthetic", track="paper")) == 3
        back = load_drives(s, [alice[0].id])[0]
    assert back.driver == "alice" and back.round == 2 and back.layout == "paper17"
    np.testing.assert_array_equal(back["s_m"], _drive("alice", 2)["s_m"])
