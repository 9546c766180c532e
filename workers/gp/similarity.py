"""How alike two fits are along s (human vs agent), from their predictive marginals.

At each station of the human grid both fits give a Gaussian N(μ, σ²) with the predictive
(inflated) σ: the latent σ shrinks with the number of rounds and would make the divergences
measure the amount of data instead of the driving. Per s:

- KL(human ‖ agent) = ln(σa/σh) + (σh² + (μh − μa)²)/(2σa²) − ½ (how badly the agent's
  distribution covers the human's, the direction imitation learning minimises);
- 2-Wasserstein W2 = sqrt((μh − μa)² + (σh − σa)²);
- Hellinger H, with H² = 1 − sqrt(2σhσa/(σh² + σa²)) · exp(−(μh − μa)²/(4(σh² + σa²)));
- band IoU of the two 99 % intervals μ ± z σ.

The fraction of the agent's points inside the human band needs the agent's raw points: they
are taken from the agent fit (`points_s_m_`, `points_y_`, kept by default) or passed in.
Summaries are means over s; the band IoU summary is Σ intersection / Σ union over s.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workers.errors import UserError
from workers.gp.driver import UNITS, DriverGP
from workers.gp.estimator import ArcLengthGP

Points = tuple[np.ndarray, np.ndarray]


@dataclass
class VariableSimilarity:
    """Similarity of one variable; curves are on `grid_s_m`."""

    name: str
    grid_s_m: np.ndarray
    fraction_inside: float  # agent points inside the human 99 % band (nan without points)
    n_agent_points: int
    mean_abs_dmean: float
    max_abs_dmean: float
    mean_kl: float
    mean_w2: float
    mean_hellinger: float
    band_iou: float
    curves: dict[str, np.ndarray] = field(default_factory=dict)

    def summary(self) -> dict[str, float | int | str]:
        return {
            "name": self.name,
            "fraction_inside": self.fraction_inside,
            "n_agent_points": self.n_agent_points,
            "mean_abs_dmean": self.mean_abs_dmean,
            "max_abs_dmean": self.max_abs_dmean,
            "mean_kl": self.mean_kl,
            "mean_w2": self.mean_w2,
            "mean_hellinger": self.mean_hellinger,
            "band_iou": self.band_iou,
        }

    def to_dict(self, curves: bool = True, stride: int = 1) -> dict[str, Any]:
        """JSON-ready; `stride` thins the per-s curves (every stride-th grid point)."""
        out: dict[str, Any] = {k: _json_float(v) for k, v in self.summary().items()}
        if curves:
            out["curves"] = {
                "s_m": self.grid_s_m[::stride].tolist(),
                **{k: [_json_float(x) for x in v[::stride]] for k, v in self.curves.items()},
            }
        return out


@dataclass
class SimilarityResult:
    """Per-variable similarities ("D" and "V" for DriverGPs, the fit's name otherwise)."""

    variables: dict[str, VariableSimilarity]

    def __getitem__(self, name: str) -> VariableSimilarity:
        return self.variables[name]

    def summary(self) -> dict[str, dict[str, float | int | str]]:
        return {k: v.summary() for k, v in self.variables.items()}

    def to_dict(self, curves: bool = True, stride: int = 1) -> dict[str, Any]:
        return {
            "units": {k: UNITS.get(k, "") for k in self.variables},
            "variables": {k: v.to_dict(curves, stride) for k, v in self.variables.items()},
        }


def _json_float(x: Any) -> Any:
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def gaussian_curves(
    mu_h: np.ndarray, sd_h: np.ndarray, mu_a: np.ndarray, sd_a: np.ndarray, z: float
) -> dict[str, np.ndarray]:
    """Per-s divergences of N(mu_h, sd_h²) and N(mu_a, sd_a²) (formulas in the module doc)."""
    d = mu_h - mu_a
    var_h, var_a = sd_h * sd_h, sd_a * sd_a
    kl = np.log(sd_a / sd_h) + (var_h + d * d) / (2.0 * var_a) - 0.5
    w2 = np.sqrt(d * d + (sd_h - sd_a) ** 2)
    bc = np.sqrt(2.0 * sd_h * sd_a / (var_h + var_a)) * np.exp(-d * d / (4.0 * (var_h + var_a)))
    hellinger = np.sqrt(np.clip(1.0 - bc, 0.0, 1.0))
    lo_h, hi_h = mu_h - z * sd_h, mu_h + z * sd_h
    lo_a, hi_a = mu_a - z * sd_a, mu_a + z * sd_a
    inter = np.clip(np.minimum(hi_h, hi_a) - np.maximum(lo_h, lo_a), 0.0, None)
    union = (hi_h - lo_h) + (hi_a - lo_a) - inter
    return {
        "dmean": d,
        "kl": np.maximum(kl, 0.0),
        "w2": w2,
        "hellinger": hellinger,
        "iou": inter / union,
        "intersection": inter,
        "union": union,
    }


def compare_fits(
    human: ArcLengthGP, agent: ArcLengthGP, agent_points: Points | None = None
) -> VariableSimilarity:
    """Similarity of two fits of one variable, on the human fit's grid."""
    if not np.isclose(float(human.track_length_m), float(agent.track_length_m)):
        raise UserError(
            f"fits on tracks of different length ({human.track_length_m} m vs "
            f"{agent.track_length_m} m); compare fits of the same track"
        )
    grid = human.grid_s_m_
    mu_h, sd_h = human.mean_, human.std_
    mu_a, sd_a = agent.predict(grid)
    z = float(human.band_z)
    curves = gaussian_curves(mu_h, sd_h, mu_a, sd_a, z)
    if agent_points is None and agent.points_s_m_.size:
        agent_points = (agent.points_s_m_, agent.points_y_)
    if agent_points is not None and np.asarray(agent_points[0]).size:
        s_pts = np.asarray(agent_points[0], dtype=np.float64)
        y_pts = np.asarray(agent_points[1], dtype=np.float64)
        if human.periodic:
            s_pts = np.mod(s_pts, float(human.track_length_m))
        m, sd = human.predict(s_pts)
        fraction = float(np.mean(np.abs(y_pts - m) <= z * sd))
        n_pts = int(s_pts.size)
    else:
        fraction, n_pts = float("nan"), 0
    inter, union = curves.pop("intersection"), curves.pop("union")
    return VariableSimilarity(
        name=human.name,
        grid_s_m=grid,
        fraction_inside=fraction,
        n_agent_points=n_pts,
        mean_abs_dmean=float(np.mean(np.abs(curves["dmean"]))),
        max_abs_dmean=float(np.max(np.abs(curves["dmean"]))),
        mean_kl=float(np.mean(curves["kl"])),
        mean_w2=float(np.mean(curves["w2"])),
        mean_hellinger=float(np.mean(curves["hellinger"])),
        band_iou=float(np.sum(inter) / np.sum(union)),
        curves=curves,
    )


def compare(
    human: ArcLengthGP | DriverGP,
    agent: ArcLengthGP | DriverGP,
    agent_points: Points | dict[str, Points] | None = None,
) -> SimilarityResult:
    """Human-likeness of `agent` along s. For DriverGPs, `agent_points` is {"D": ..., "V": ...}."""
    if isinstance(human, DriverGP) and isinstance(agent, DriverGP):
        pts = agent_points if isinstance(agent_points, dict) else {}
        return SimilarityResult(
            {
                name: compare_fits(h, agent.fits()[name], pts.get(name))
                for name, h in human.fits().items()
            }
        )
    if isinstance(human, ArcLengthGP) and isinstance(agent, ArcLengthGP):
        if isinstance(agent_points, dict):
            raise UserError("for two ArcLengthGPs pass agent_points as (s_m, y)")
        return SimilarityResult({human.name: compare_fits(human, agent, agent_points)})
    raise UserError("compare two DriverGPs or two ArcLengthGPs, not a mix")
