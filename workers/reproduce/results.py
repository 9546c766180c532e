"""What a study produced, the same whichever executor ran it; saved beside the report.

`StudyResults` holds the human band, one `TrainingOutcome` per training and one
`EvalOutcome` per evaluation (its summary keys are `EvalResult.summary()`'s, plus the
lap-to-lap variance ratios computed here when the evaluation drove two or more rounds).
Traces are kept thinned, for the figures.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from workers.pipeline.report import json_safe

if TYPE_CHECKING:
    from workers.reproduce.plan import EvalSpec

TRACE_KEYS = ("station_in_lap", "D", "V", "round")
RESULTS_FILE = "results.json"
TRACES_FILE = "traces.npz"
BAND_KEYS = ("s_m", "D_mean", "D_std", "V_mean", "V_std")
# The fields that name a drive, shared by EvalSpec and EvalOutcome.
DRIVE_FIELDS = ("id", "training", "mode", "stage", "track", "layout", "layout_seed")


@dataclass
class TrainingOutcome:
    id: str
    checkpoint: str | None  # a path (local) or "run:<id>" (service)
    steps: int
    seconds: float
    run_id: int | None = None  # the service's run
    error: str | None = None
    # None: trained by this study; else where it came from (`--trained`, trained.py)
    source: str | None = None


@dataclass
class EvalOutcome:
    id: str  # EvalSpec.id
    training: str
    mode: str
    stage: str
    track: str | None
    layout: str | None
    layout_seed: int | None
    summary: dict[str, Any]
    seconds: float
    trace: dict[str, np.ndarray] | None = None  # TRACE_KEYS, thinned
    band: dict[str, np.ndarray] | None = None  # the human band driven against (BAND_KEYS)
    agent_band: dict[str, np.ndarray] | None = None  # the agent's own GP fit (BAND_KEYS)
    barricades: list[dict[str, Any]] = field(default_factory=list)
    error: str | None = None

    @classmethod
    def failed(cls, spec: EvalSpec, error: str, seconds: float = 0.0) -> EvalOutcome:
        """A drive of `spec` (an EvalSpec) that did not happen or did not finish."""
        return cls(**drive_fields(spec), summary={}, seconds=seconds, error=error)


def drive_fields(spec: EvalSpec) -> dict[str, Any]:
    """The EvalOutcome fields that name a drive: its EvalSpec's."""
    return {k: getattr(spec, k) for k in DRIVE_FIELDS}


@dataclass
class StudyResults:
    profile: dict[str, Any]
    plan: dict[str, Any]
    executor: str  # "local" or "service <url>"
    human_band: dict[str, np.ndarray] | None = None  # of the training road
    expert_rounds: int = 0
    trainings: dict[str, TrainingOutcome] = field(default_factory=dict)
    evaluations: list[EvalOutcome] = field(default_factory=list)
    stage_seconds: dict[str, float] = field(default_factory=dict)
    synthetic: bool = True  # the expert is the synthetic driver model
    notes: list[str] = field(default_factory=list)
    command: str = ""  # the command that ran the study (the claims' "command")

    def evals(self, **where: Any) -> list[EvalOutcome]:
        """The successful evaluations whose fields equal `where` (training may be a group
        prefix through `group=`)."""
        group = where.pop("group", None)
        out = []
        for e in self.evaluations:
            if e.error is not None:
                continue
            if group is not None and not e.training.startswith(f"{group}-s"):
                continue
            if all(getattr(e, k) == v for k, v in where.items()):
                out.append(e)
        return out

    def save(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {}
        if self.human_band is not None:
            for k in BAND_KEYS:
                arrays[f"human/{k}"] = np.asarray(self.human_band[k])
        evals = []
        for e in self.evaluations:
            d = {k: v for k, v in e.__dict__.items() if k not in ("trace", "band", "agent_band")}
            if e.trace is not None:
                for k in TRACE_KEYS:
                    arrays[f"trace/{e.id}/{k}"] = np.asarray(e.trace[k])
            for name, b in (("band", e.band), ("agent", e.agent_band)):
                if b is not None:
                    for k in BAND_KEYS:
                        arrays[f"{name}/{e.id}/{k}"] = np.asarray(b[k])
            evals.append(d)
        doc = {
            "profile": self.profile,
            "plan": self.plan,
            "executor": self.executor,
            "expert_rounds": self.expert_rounds,
            "trainings": {k: v.__dict__ for k, v in self.trainings.items()},
            "evaluations": evals,
            "stage_seconds": self.stage_seconds,
            "synthetic": self.synthetic,
            "notes": self.notes,
            "command": self.command,
        }
        (folder / RESULTS_FILE).write_text(json.dumps(json_safe(doc), indent=1))
        np.savez_compressed(folder / TRACES_FILE, **arrays)

    @classmethod
    def load(cls, folder: Path) -> StudyResults:
        doc = json.loads((folder / RESULTS_FILE).read_text())
        arrays: dict[str, np.ndarray] = {}
        if (folder / TRACES_FILE).is_file():
            with np.load(folder / TRACES_FILE) as z:
                arrays = {k: z[k] for k in z.files}
        out = cls(doc["profile"], doc["plan"], doc["executor"])
        out.expert_rounds = doc.get("expert_rounds", 0)
        out.stage_seconds = doc.get("stage_seconds", {})
        out.synthetic = doc.get("synthetic", True)
        out.notes = doc.get("notes", [])
        out.command = doc.get("command", "")
        if "human/s_m" in arrays:
            out.human_band = {k: arrays[f"human/{k}"] for k in BAND_KEYS}
        out.trainings = {k: TrainingOutcome(**v) for k, v in doc["trainings"].items()}
        for d in doc["evaluations"]:
            e = EvalOutcome(**d)
            if f"trace/{e.id}/D" in arrays:
                e.trace = {k: arrays[f"trace/{e.id}/{k}"] for k in TRACE_KEYS}
            if f"band/{e.id}/s_m" in arrays:
                e.band = {k: arrays[f"band/{e.id}/{k}"] for k in BAND_KEYS}
            if f"agent/{e.id}/s_m" in arrays:
                e.agent_band = {k: arrays[f"agent/{e.id}/{k}"] for k in BAND_KEYS}
            out.evaluations.append(e)
        return out


def band_from_checkpoint_band(band: dict[str, Any]) -> dict[str, np.ndarray]:
    """A checkpoint's human band (grid step + arrays) in BAND_KEYS form."""
    mean = np.asarray(band["D_mean"], np.float64)
    return {
        "s_m": np.arange(len(mean)) * float(band["grid_step_m"]),
        "D_mean": mean,
        "D_std": np.asarray(band["D_std"], np.float64),
        "V_mean": np.asarray(band["V_mean"], np.float64),
        "V_std": np.asarray(band["V_std"], np.float64),
    }


def thin_trace(
    station: np.ndarray, d: np.ndarray, v: np.ndarray, rounds: np.ndarray, every: int = 2
) -> dict[str, np.ndarray]:
    """Every `every`-th step (10 Hz -> 5 Hz): enough for a figure, a tenth of the file."""
    return {
        "station_in_lap": np.asarray(station, np.float32)[::every],
        "D": np.asarray(d, np.float32)[::every],
        "V": np.asarray(v, np.float32)[::every],
        "round": np.asarray(rounds, np.int32)[::every],
    }


def gp_band(driver_gp: Any, step_m: float = 5.0) -> dict[str, np.ndarray]:
    """A DriverGP's mean and predictive std on a grid of `step_m` (BAND_KEYS form)."""
    grid = np.arange(0.0, float(driver_gp.track_length_m), step_m)
    d_mean, d_std = driver_gp.D_.predict(grid)
    v_mean, v_std = driver_gp.V_.predict(grid)
    return {"s_m": grid, "D_mean": d_mean, "D_std": d_std, "V_mean": v_mean, "V_std": v_std}
