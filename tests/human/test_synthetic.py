import numpy as np

from workers.human.expert import lane_keeping_rms, select_expert
from workers.human.profiles import DEFAULT_PROFILES, STEADY
from workers.human.synth import record_session, synthesize
from workers.sim import get_layout, get_track


def test_default_experiment_shape(default_demos):
    for p in DEFAULT_PROFILES:
        mine = [d for d in default_demos if d.driver == p.name]
        assert [d.round for d in mine] == list(range(1, 11))
        assert [d.practice for d in mine] == [True] * 2 + [False] * 8
        assert all(d.source == "synthetic" for d in mine)
        # 10 Hz samples, one lap each.
        for d in mine:
            assert np.allclose(np.diff(d["t_s"]), 0.1)
            assert np.all(np.diff(d["s_m"]) > 0)


def test_unsteady_participants_are_measurably_less_stable_and_not_picked(default_demos):
    choice = select_expert(default_demos)
    assert choice.driver == STEADY.name
    rms = {s.driver: s.lane_keeping_rms_m for s in choice.scores}
    for unsteady in ("participant-3", "participant-4"):
        assert rms[unsteady] > 1.5 * rms[choice.driver]


def test_expert_passes_every_barricade_by_changing_lanes(default_demos):
    expert = [d for d in default_demos if d.driver == STEADY.name and not d.practice]
    track = get_track("paper")
    layout = get_layout("paper17", track)
    assert len(expert) == 8
    for d in expert:
        assert "end_reason" not in d.meta  # no collision, no leaving the road
        s = d.station_in_lap(track.length_m)
        for o in layout.obstacles:
            i = np.argmin(np.abs(s - o.station_m))
            # At the barricade the car is settled in the other lane.
            assert np.sign(d["D_m"][i]) == -np.sign(o.track_position_m)
            assert abs(d["D_m"][i]) > 2.0
        # In lane except while changing lanes: every visit near the divider is a crossing
        # from one lane to the other, not a wobble, and the car never nears an edge.
        near = np.abs(d["D_m"]) < 1.5
        edges = np.flatnonzero(np.diff(near.astype(int)))
        for enter, leave in zip(edges[::2], edges[1::2], strict=False):
            assert np.sign(d["D_m"][enter]) != np.sign(d["D_m"][leave + 1])
        assert len(edges) // 2 <= 2 * len(layout)
        assert np.max(np.abs(d["D_m"])) < 4.8


def test_rounds_differ_from_each_other(default_demos):
    expert = [d for d in default_demos if d.driver == STEADY.name and not d.practice]
    grid = np.arange(100.0, 4500.0, 1.0)
    L = get_track("paper").length_m
    D = np.array([np.interp(grid, d.station_in_lap(L), d["D_m"]) for d in expert])
    V = np.array([np.interp(grid, d.station_in_lap(L), d["V_kmh"]) for d in expert])
    assert np.max(D.std(axis=0)) > 0.5  # lane changes start at different places
    assert np.median(V.std(axis=0)) > 1.0  # and speeds vary


def test_practice_rounds_are_excluded(default_demos):
    chosen = select_expert(default_demos).driver
    expert = [d for d in default_demos if d.driver == chosen and not d.practice]
    assert len(expert) == 8 and not any(d.practice for d in expert)
    # A wild practice round does not change a participant's score.
    practice = expert[0].__class__(**{**expert[0].__dict__, "practice": True, "round": 0})
    practice.samples = {**practice.samples, "D_m": practice.samples["D_m"] * 0 + 5.0}
    assert select_expert([practice, *expert]).scores[0].lane_keeping_rms_m == lane_keeping_rms(
        expert
    )


def test_same_seed_same_drives():
    a = record_session(STEADY, practice_rounds=0, rounds=1, seed=5)
    b = record_session(STEADY, practice_rounds=0, rounds=1, seed=5)
    c = record_session(STEADY, practice_rounds=0, rounds=1, seed=6)
    assert all(np.array_equal(a[0][k], b[0][k]) for k in a[0].samples)
    assert not np.array_equal(a[0]["D_m"], c[0]["D_m"])


def test_sessions_in_processes_are_the_same_drives():
    two = DEFAULT_PROFILES[:2]
    kw = dict(track="gen314", layout="gaussian", layout_seed=1, practice_rounds=0, rounds=1)
    serial, parallel = synthesize(two, **kw), synthesize(two, **kw, jobs=2)
    assert [(d.driver, d.round) for d in parallel] == [(d.driver, d.round) for d in serial]
    for a, b in zip(serial, parallel, strict=True):
        assert all(np.array_equal(a[k], b[k]) for k in a.samples)


def test_a_daemonic_process_drives_the_sessions_itself(monkeypatch):
    import workers.human.synth as synth

    def refuse(*args, **kwargs):
        raise AssertionError("a daemonic process started a pool")

    monkeypatch.setattr(synth, "_may_spawn", lambda: False)
    monkeypatch.setattr(synth, "_sessions_in_processes", refuse)
    two = DEFAULT_PROFILES[:2]
    drives = synthesize(two, track="gen314", practice_rounds=0, rounds=1, jobs=2)
    assert [d.driver for d in drives] == [p.name for p in two]


def test_a_script_read_from_stdin_is_not_spawned(monkeypatch):
    """Spawned children re-import the main script; `<stdin>` cannot be, so no pool."""
    import sys
    import types

    import workers.human.synth as synth

    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace(__file__="<stdin>"))
    assert synth._may_spawn() is False
    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace(__file__=__file__))
    assert synth._may_spawn() is True
    monkeypatch.setitem(sys.modules, "__main__", types.SimpleNamespace())  # python -c
    assert synth._may_spawn() is True


def test_drives_any_track_and_layout():
    for track, layout in (("gen314", "gaussian"), ("gen314", "clusters"), ("paper", "alternating")):
        drives = record_session(STEADY, track, layout, layout_seed=1, practice_rounds=0, rounds=1)
        assert len(drives) == 1 and "end_reason" not in drives[0].meta, (track, layout)
        lay = get_layout(layout, track, 1)
        s = drives[0].station_in_lap(get_track(track).length_m)
        for o in lay.obstacles:
            i = np.argmin(np.abs(s - o.station_m))
            assert np.sign(drives[0]["D_m"][i]) == -np.sign(o.track_position_m)
