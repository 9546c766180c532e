"""The expert that the reward imitates: human drives -> DriverGP -> HumanReference + RSI.

Training needs (1) the expert's GP means and 100 bounded sample paths for the reward and
(2) the expert's samples for reference state initialisation. `training_expert` builds both
once per output folder and caches them in `<out>/expert/` (reference.npz, rsi.npz,
human_gp.bin), so a resumed run uses exactly the same reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from workers.errors import UserError

if TYPE_CHECKING:
    from workers.gp.driver import DriverGP
    from workers.human.drive import Drive
    from workers.rewards.reference import HumanReference
    from workers.rl.config import TrainConfig
    from workers.rl.rsi import ReferenceStateSampler

N_SAMPLE_PATHS = 100  # the paper's 100 bounded samples
EXPERT_DIR = "expert"


@dataclass
class Expert:
    reference: HumanReference
    rsi: ReferenceStateSampler
    human_gp: bytes | None  # DriverGP.to_bytes(), for GP-to-GP comparison in evaluation


def road_heading_fn(track: Any) -> Any:
    """s (m, in the lap) -> the road's world heading there (rad), for RSI headings."""

    def road_heading(s: np.ndarray) -> np.ndarray:
        return np.array([track.pose(float(x), 0.0)[2] for x in np.asarray(s)])

    return road_heading


def track_length_m(track: str) -> float:
    """The lap length of a track (m): what a DriverGP of drives on it is fitted over."""
    import workers.sim as sim

    return float(sim.get_track(track).length_m)


def expert_drives(
    track: str = "paper",
    layout: str = "paper17",
    layout_seed: int | None = None,
    seed: int = 0,
    progress: Any = None,
) -> list[Drive]:
    """The expert's recorded rounds (practice left out): the synthetic participants of
    `workers.human` drive a session, the steadiest one is chosen (as the paper chose its
    expert). `progress(fraction, text)` hears how far the session has got."""
    from workers.human.expert import select_expert
    from workers.human.synth import default_expert_drives, synthesize

    if track == "paper" and layout == "paper17" and layout_seed is None and progress is None:
        return default_expert_drives(seed=seed)  # cached per process (the same drives)
    drives = synthesize(
        track=track, layout=layout, layout_seed=layout_seed, seed=seed, progress=progress
    )
    choice = select_expert(drives)
    return [d for d in drives if d.driver == choice.driver and not d.practice]


def expert_driver(
    track: str = "paper", layout: str = "paper17", layout_seed: int | None = None, seed: int = 0
) -> str:
    """Which participant `expert_drives` chooses as the expert of this road."""
    return expert_drives(track, layout, layout_seed, seed)[0].driver


def participant_drives(
    driver: str,
    track: str,
    layout: str,
    layout_seed: int | None = None,
    seed: int = 0,
    progress: Any = None,
) -> list[Drive]:
    """One participant's recorded rounds of a session on this road, seeded as in the
    session of all participants (`synthesize` gives participant i the seed `seed + i`), so
    on the road where `driver` was chosen these are exactly the expert's drives."""
    from workers.human.profiles import DEFAULT_PROFILES
    from workers.human.synth import record_session

    names = [p.name for p in DEFAULT_PROFILES]
    if driver not in names:
        raise UserError(f"unknown participant {driver!r}; one of {', '.join(names)}")
    i = names.index(driver)
    part = None if progress is None else (lambda f: progress(f, f"{driver} driving"))
    drives = record_session(DEFAULT_PROFILES[i], track, layout, layout_seed, seed=seed + i,
                            progress=part)  # fmt: skip
    return [d for d in drives if not d.practice]


def build_expert(
    drives: list[Drive],
    track: str,
    *,
    gp: DriverGP | None = None,
    speed_range_kmh: tuple[float, float] | None = None,
    seed: int = 0,
) -> Expert:
    """Fit the expert's DriverGP (unless `gp` is the fit already made), draw the bounded
    sample paths, pool the RSI states of `drives`."""
    import workers.sim as sim
    from workers.gp.driver import DriverGP
    from workers.rewards.reference import HumanReference
    from workers.rl.rsi import DEFAULT_SPEED_RANGE_KMH, ReferenceStateSampler

    road = sim.get_track(track)
    if gp is None:
        gp = DriverGP(road.length_m).fit(drives)
    reference = HumanReference.from_driver_gp(gp, road.length_m, N_SAMPLE_PATHS, seed)
    rsi = ReferenceStateSampler.from_drives(
        drives, road.length_m, speed_range_kmh or DEFAULT_SPEED_RANGE_KMH, road_heading_fn(road)
    )
    return Expert(reference, rsi, gp.to_bytes())


def save_expert(expert: Expert, folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    expert.reference.save(folder / "reference.npz")
    r = expert.rsi
    arrays: dict[str, np.ndarray] = {
        "station_m": r.station_m,
        "track_position_m": r.track_position_m,
    }
    if r.heading_rad is not None:
        arrays["heading_rad"] = r.heading_rad
    np.savez_compressed(folder / "rsi.npz", **arrays)
    if expert.human_gp is not None:
        (folder / "human_gp.bin").write_bytes(expert.human_gp)


def load_expert(folder: Path, speed_range_kmh: tuple[float, float]) -> Expert:
    from workers.rewards.reference import HumanReference
    from workers.rl.rsi import ReferenceStateSampler

    reference = HumanReference.load(folder / "reference.npz")
    with np.load(folder / "rsi.npz") as z:
        rsi = ReferenceStateSampler(
            z["station_m"], z["track_position_m"],
            z["heading_rad"] if "heading_rad" in z.files else None,
            speed_range_kmh, reference.track_length_m,
        )  # fmt: skip
    gp_file = folder / "human_gp.bin"
    return Expert(reference, rsi, gp_file.read_bytes() if gp_file.is_file() else None)


def is_cached(out_dir: Path) -> bool:
    folder = Path(out_dir) / EXPERT_DIR
    return (folder / "reference.npz").is_file() and (folder / "rsi.npz").is_file()


def training_expert(
    config: TrainConfig,
    out_dir: str | Path,
    *,
    drives: list[Drive] | None = None,
    gp: DriverGP | None = None,
) -> Expert:
    """The run's expert: cached in out_dir; else from config.reference_path; else built
    from `drives` (and their `gp`, when already fitted) or from the synthetic expert."""
    from workers.rewards.reference import HumanReference
    from workers.rl.rsi import ReferenceStateSampler

    out = Path(out_dir)
    if is_cached(out):
        return load_expert(out / EXPERT_DIR, config.rsi_speed_kmh)
    if config.reference_path is not None:
        path = Path(config.reference_path)
        if path.is_dir():
            expert = load_expert(path, config.rsi_speed_kmh)
        elif path.is_file():
            reference = HumanReference.load(path)
            rsi = ReferenceStateSampler.from_reference(reference, config.rsi_speed_kmh)
            expert = Expert(reference, rsi, None)
        else:
            raise UserError(f"reference_path {path} does not exist; pass a .npz or folder")
    else:
        if drives is None:
            drives = expert_drives(
                config.track, config.layout, config.layout_seed, config.expert_seed
            )
        expert = build_expert(
            drives, config.track, gp=gp, speed_range_kmh=config.rsi_speed_kmh,
            seed=config.expert_seed,
        )  # fmt: skip
    save_expert(expert, out / EXPERT_DIR)
    return expert


def human_band(expert: Expert) -> dict[str, Any]:
    """What a checkpoint carries of the expert: the GP means and σ on the grid, and the
    DriverGP itself when known (evaluation compares GP to GP)."""
    reference = expert.reference
    band: dict[str, Any] = {
        "grid_step_m": reference.grid_step_m,
        "track_length_m": reference.track_length_m,
        "D_mean": reference.D_mean.astype(np.float32),
        "D_std": reference.D_std.astype(np.float32),
        "V_mean": reference.V_mean.astype(np.float32),
        "V_std": reference.V_std.astype(np.float32),
    }
    if expert.human_gp is not None:
        band["human_gp"] = expert.human_gp
    return band
