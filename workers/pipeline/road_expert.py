"""The human reference on any road: the synthetic expert drives it, once, and is cached.

A checkpoint carries the band of the expert it imitated, on the road it trained on. On
another road (track, layout, layout seed) that band says nothing: the expert's lane
changes sit at that road's barricades and its speeds follow that road's curves. So the
same synthetic participant drives the new road (a session of the synthetic driver model
of `workers.human`, seeded as in the session where it was chosen) and the DriverGP of its
recorded rounds gives the band. The same person, not the steadiest one on the new road:
human-likeness there is likeness to the expert the agent imitated, as it would be with
people. Which participant that is, is found once on the road where the expert was chosen
(`chosen_on`, the paper's road by default: `select_expert` over all participants).
All synthetic data.

Driving a session takes a minute or more (`meta.json` records the seconds; README
"Evaluation on any road" has the figures), so each expert is cached under
`$DRIVELAB_HOME/cache/experts/<key>/` (`workers.pipeline.cache`), one folder per
(track, layout, layout seed, expert seed, participant); `meta.json`, written last, marks
a complete one. The choice of participant is cached beside (`choice-<key>.json`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from workers.pipeline.expert import Expert

CACHE_NAME = "experts"
CACHE_VERSION = 2
PAPER_ROAD = ("paper", "paper17", None)  # where the default expert is chosen
DRIVE_SHARE = 0.9  # of the progress bar: the session's driving (the GP fit is the rest)


def road_key(track: str, layout: str, layout_seed: int | None, expert_seed: int) -> str:
    """The cache name of one road (with the expert's seed)."""
    from workers.sim.layouts import SEEDED_LAYOUTS

    # An unseeded layout is the same road whatever seed is named (`get_layout`).
    seed = layout_seed if layout in SEEDED_LAYOUTS else None
    if layout in SEEDED_LAYOUTS and seed is None:
        seed = 0  # get_layout's default seed: the same road as seed 0
    return f"v{CACHE_VERSION}-{track}-{layout}-{seed}-e{expert_seed}"


def default_cache_dir() -> Path:
    from workers.pipeline.cache import cache_dir

    return cache_dir(CACHE_NAME)


def chosen_expert(
    road: tuple[str, str, int | None] = PAPER_ROAD, expert_seed: int = 0,
    cache_dir: str | Path | None = None, progress: Any = None,
) -> str:  # fmt: skip
    """The participant chosen as the expert on `road` (all participants drive it once:
    minutes; then cached)."""
    from workers.pipeline.expert import expert_drives

    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = folder / f"choice-{road_key(*road, expert_seed)}.json"
    if path.is_file():
        return str(json.loads(path.read_text())["expert"])
    started = time.perf_counter()
    if progress is not None:
        progress(0.0, f"choosing the expert on {road[0]}/{road[1]} (once)")
    drives = expert_drives(*road, expert_seed, progress=progress)
    driver = drives[0].driver
    folder.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"expert": driver, "road": list(road), "expert_seed": expert_seed,
                               "session_s": round(time.perf_counter() - started, 1),
                               "synthetic": True}))  # fmt: skip
    tmp.replace(path)
    return driver


def cached_meta(
    track: str, layout: str, layout_seed: int | None, expert_seed: int = 0,
    cache_dir: str | Path | None = None, driver: str | None = None,
) -> dict[str, Any] | None:  # fmt: skip
    """What the cache knows of this road's expert (build seconds, driver), None if not
    built; `driver` None: the one of any participant."""
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = road_key(track, layout, layout_seed, expert_seed)
    for meta in sorted(folder.glob(f"{key}-*/meta.json")):
        if driver is None or meta.parent.name == f"{key}-{driver}":
            return json.loads(meta.read_text())
    return None


def road_expert(
    track: str,
    layout: str,
    layout_seed: int | None,
    expert_seed: int = 0,
    *,
    chosen_on: tuple[str, str, int | None] = PAPER_ROAD,
    cache_dir: str | Path | None = None,
    progress: Any = None,
) -> Expert:
    """The synthetic expert (the participant chosen on `chosen_on`) on this road, from the
    cache or driven now (and cached). `progress(fraction, text)` hears the driving."""
    from workers.pipeline.expert import (
        build_expert,
        load_expert,
        participant_drives,
        save_expert,
    )
    from workers.rl.rsi import DEFAULT_SPEED_RANGE_KMH
    from workers.sim import get_layout, get_track

    get_track(track)  # an unknown name is the user's mistake, told before minutes of work
    get_layout(layout, track, layout_seed)

    def say(frac: float, text: str) -> None:
        if progress is not None:
            progress(frac, text)

    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    driver = chosen_expert(chosen_on, expert_seed, folder, progress)
    target = folder / f"{road_key(track, layout, layout_seed, expert_seed)}-{driver}"
    if (target / "meta.json").is_file():
        return load_expert(target, DEFAULT_SPEED_RANGE_KMH)
    started = time.perf_counter()
    say(0.0, f"synthetic expert ({driver}) driving {track}/{layout} (once)")
    drives = participant_drives(
        driver, track, layout, layout_seed, expert_seed,
        progress=lambda f, text: say(DRIVE_SHARE * f, f"synthetic expert: {text}"),
    )  # fmt: skip
    driven = time.perf_counter()
    say(DRIVE_SHARE, "fitting the synthetic expert's GP")
    expert = build_expert(drives, track, seed=expert_seed)
    fitted = time.perf_counter()
    save_expert(expert, target)
    meta = {
        "track": track,
        "layout": layout,
        "layout_seed": layout_seed,
        "expert_seed": expert_seed,
        "expert": driver,
        "chosen_on": list(chosen_on),
        "rounds": len(drives),
        "drive_s": round(driven - started, 1),
        "fit_s": round(fitted - driven, 1),
        "synthetic": True,
    }
    tmp = target / "meta.json.tmp"
    tmp.write_text(json.dumps(meta, indent=1))
    tmp.replace(target / "meta.json")  # written last: its presence marks a complete cache
    say(1.0, "synthetic expert ready")
    return expert


def road_band(
    track: str,
    layout: str,
    layout_seed: int | None,
    expert_seed: int = 0,
    *,
    chosen_on: tuple[str, str, int | None] = PAPER_ROAD,
    cache_dir: str | Path | None = None,
    progress: Any = None,
) -> dict[str, Any]:
    """The band an evaluation on this road measures against (`expert.human_band`), with
    where it comes from."""
    from workers.pipeline.expert import human_band

    expert = road_expert(track, layout, layout_seed, expert_seed, chosen_on=chosen_on,
                         cache_dir=cache_dir, progress=progress)  # fmt: skip
    band = human_band(expert)
    band["source"] = (
        f"synthetic expert on {track}/{layout}/{layout_seed} (expert seed {expert_seed})"
    )
    return band
