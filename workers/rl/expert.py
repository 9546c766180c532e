"""The expert that the reward imitates: human drives -> DriverGP -> HumanReference + RSI.

Training needs (1) the expert's GP means and 100 bounded sample paths for the reward and
(2) the expert's samples for reference state initialisation. Both are built once per
output folder and cached in `<out>/expert/` (reference.npz, rsi.npz, human_gp.bin), so a
resumed run uses exactly the same reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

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


_road_heading_fn = road_heading_fn  # the name workers/jobs/train.py imports


def expert_drives(config: TrainConfig) -> list[Any]:
    """The expert's recorded rounds (practice left out) on the config's track and layout:
    the synthetic participants of `workers.human`, the most stable one chosen as expert
    (as the paper chose its expert)."""
    from workers.human.synth import default_expert_drives, synthesize

    if config.track == "paper" and config.layout == "paper17" and config.layout_seed is None:
        return default_expert_drives(seed=config.expert_seed)
    from workers.human.expert import select_expert

    drives = synthesize(track=config.track, layout=config.layout,
                        layout_seed=config.layout_seed, seed=config.expert_seed)  # fmt: skip
    choice = select_expert(drives)
    return [d for d in drives if d.driver == choice.driver and not d.practice]


def build_expert(config: TrainConfig, drives: list[Any], seed: int = 0) -> Expert:
    """Fit the expert's DriverGP, draw the bounded sample paths, pool the RSI states."""
    import workers.sim as sim
    from workers.gp.driver import DriverGP

    track = sim.get_track(config.track)
    gp = DriverGP(track.length_m).fit(drives)
    reference = HumanReference.from_driver_gp(gp, track.length_m, N_SAMPLE_PATHS, seed)
    rsi = ReferenceStateSampler.from_drives(
        drives, track.length_m, config.rsi_speed_kmh, road_heading_fn(track)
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
    reference = HumanReference.load(folder / "reference.npz")
    with np.load(folder / "rsi.npz") as z:
        rsi = ReferenceStateSampler(
            z["station_m"], z["track_position_m"],
            z.get("heading_rad", None),
            speed_range_kmh, reference.track_length_m,
        )  # fmt: skip
    gp_file = folder / "human_gp.bin"
    return Expert(reference, rsi, gp_file.read_bytes() if gp_file.is_file() else None)


def expert_setup(config: TrainConfig, out_dir: Path) -> Expert:
    """The run's expert: cached in out_dir, else from reference_path, else built."""
    folder = out_dir / EXPERT_DIR
    if (folder / "reference.npz").is_file() and (folder / "rsi.npz").is_file():
        return load_expert(folder, config.rsi_speed_kmh)
    if config.reference_path is not None:
        path = Path(config.reference_path)
        if path.is_dir():
            expert = load_expert(path, config.rsi_speed_kmh)
        else:
            if not path.is_file():
                raise ValueError(f"reference_path {path} does not exist; pass a .npz or folder")
            reference = HumanReference.load(path)
            expert = Expert(reference, ReferenceStateSampler.from_reference(
                reference, config.rsi_speed_kmh), None)  # fmt: skip
    else:
        expert = build_expert(config, expert_drives(config), seed=config.expert_seed)
    save_expert(expert, folder)
    return expert
