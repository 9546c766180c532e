"""`DriverGP`: the pair of fits D(s) and V(s) of one driver, from drives or arrays."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, Protocol

import numpy as np
from sklearn.exceptions import NotFittedError

from workers.errors import UserError
from workers.gp import io as gp_io
from workers.gp.estimator import ArcLengthGP, NoiseModel
from workers.gp.progress import Progress, scaled

VARIABLES = ("D", "V")
UNITS = {"D": "m", "V": "km/h"}
SHAREABLE = ("points_s_m_", "points_round_")


class DriveLike(Protocol):
    """What DriverGP reads from a `workers.human.drive.Drive`."""

    samples: dict[str, np.ndarray]
    round: int
    practice: bool
    driver: str

    def station_in_lap(self, track_length_m: float) -> np.ndarray: ...


class DriverGP:
    """Fits of track position D (m) and speed V (km/h) over the station in the lap.

    `noise`: "heteroscedastic" (the default) learns a noise level that follows the rounds'
    own spread along s, so the 99 % band is ±0.4 m on D where the expert's rounds agree and
    wide only at lane changes, and sample paths spread like the rounds; "homoscedastic" is
    the paper's single noise level (a D band of ±1.7 m everywhere for the default expert).
    `gp_params` go to both `ArcLengthGP`s; `d_params` / `v_params` override them per variable.
    Learned: `D_`, `V_` (ArcLengthGP), `driver_`, `rounds_` (the drives' round numbers).
    """

    def __init__(
        self,
        track_length_m: float,
        *,
        noise: NoiseModel = "heteroscedastic",
        grid_step_m: float = 1.0,
        d_params: dict[str, Any] | None = None,
        v_params: dict[str, Any] | None = None,
        **gp_params: Any,
    ) -> None:
        self.track_length_m = track_length_m
        self.noise = noise
        self.grid_step_m = grid_step_m
        self.d_params = dict(d_params or {})
        self.v_params = dict(v_params or {})
        self.gp_params = gp_params

    def _make(self, name: str) -> ArcLengthGP:
        params: dict[str, Any] = {"noise": self.noise, "grid_step_m": self.grid_step_m}
        params.update(self.gp_params)
        params.update(self.d_params if name == "D" else self.v_params)
        return ArcLengthGP(self.track_length_m, name=name, **params)

    def fit(self, drives: Sequence[DriveLike], progress: Progress | None = None) -> DriverGP:
        """Fit from drives of one driver; practice rounds are left out."""
        used = [d for d in drives if not d.practice]
        if not used:
            raise UserError(
                f"no non-practice drives among {len(drives)}; the GP is fitted to the "
                "recorded rounds after the practice rounds: record more rounds"
            )
        drivers = sorted({d.driver for d in used})
        if len(drivers) > 1:
            raise UserError(
                f"drives of several drivers ({', '.join(drivers)}); fit one driver at a time "
                "(choose one with --driver)"
            )
        length = float(self.track_length_m)
        s = np.concatenate([d.station_in_lap(length) for d in used])
        dd = np.concatenate([d.samples["D_m"] for d in used])
        vv = np.concatenate([d.samples["V_kmh"] for d in used])
        # One id per drive: two sessions may both have a "round 3".
        ids = np.concatenate([np.full(len(d.samples["s_m"]), i) for i, d in enumerate(used)])
        self.fit_arrays(s, dd, vv, ids, progress=progress)
        self.driver_ = drivers[0]
        self.rounds_ = [int(d.round) for d in used]
        return self

    def fit_arrays(
        self,
        s_m: np.ndarray,
        D_m: np.ndarray,
        V_kmh: np.ndarray,
        round_ids: np.ndarray,
        progress: Progress | None = None,
    ) -> DriverGP:
        self.D_ = self._make("D").fit(s_m, D_m, round_ids, progress=scaled(progress, 0.0, 0.5))
        self.V_ = self._make("V").fit(s_m, V_kmh, round_ids, progress=scaled(progress, 0.5, 1.0))
        self.driver_ = ""
        self.rounds_ = [int(r) for r in np.unique(round_ids)]
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "D_"):
            raise NotFittedError(
                "This DriverGP is not fitted yet; call fit(drives) or fit_arrays(...) first"
            )

    def fits(self) -> dict[str, ArcLengthGP]:
        self._check_fitted()
        return {"D": self.D_, "V": self.V_}

    def sample_paths(
        self,
        n: int = 100,
        seed: int = 0,
        kind: Literal["predictive", "latent"] = "predictive",
        progress: Progress | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(D paths, V paths), each (n, G) and inside its 99 % band; seeds derive from `seed`."""
        self._check_fitted()
        seed_d, seed_v = np.random.SeedSequence(seed).generate_state(2)
        return (
            self.D_.sample_paths(n, int(seed_d), kind, scaled(progress, 0.0, 0.5, "D: ")),
            self.V_.sample_paths(n, int(seed_v), kind, scaled(progress, 0.5, 1.0, "V: ")),
        )

    def summary(self) -> dict[str, Any]:
        return {"driver": self.driver_, **{k: gp.summary() for k, gp in self.fits().items()}}

    # ------------------------------------------------------------------ storage
    def to_bytes(self) -> bytes:
        arrays: dict[str, np.ndarray] = {}
        metas: dict[str, Any] = {}
        states = {key: gp._state() for key, gp in self.fits().items()}
        # D and V usually share their stations and round ids: store those once.
        shared = [k for k in SHAREABLE if np.array_equal(states["D"][0][k], states["V"][0][k])]
        for k in shared:
            arrays[f"shared__{k}"] = states["D"][0][k]
        for key, (a, m) in states.items():
            arrays.update({f"{key}__{k}": v for k, v in a.items() if k not in shared})
            metas[key] = m
        meta = {
            "shared": shared,
            "kind": "DriverGP",
            "track_length_m": self.track_length_m,
            "noise": self.noise,
            "grid_step_m": self.grid_step_m,
            "driver": self.driver_,
            "rounds": self.rounds_,
            "fits": metas,
        }
        return gp_io.pack(arrays, meta)

    @classmethod
    def from_bytes(cls, data: bytes) -> DriverGP:
        arrays, meta = gp_io.unpack(data)
        if meta.get("kind") != "DriverGP":
            raise UserError(f"this GP file holds a {meta.get('kind')}, not a DriverGP")
        out = cls(meta["track_length_m"], noise=meta["noise"], grid_step_m=meta["grid_step_m"])
        for key in VARIABLES:
            prefix = f"{key}__"
            sub = {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}
            sub.update({k: arrays[f"shared__{k}"] for k in meta.get("shared", [])})
            setattr(out, f"{key}_", ArcLengthGP._from_state(sub, meta["fits"][key]))
        out.driver_ = meta["driver"]
        out.rounds_ = list(meta["rounds"])
        return out

    def save(self, path: str) -> None:
        gp_io.write_bytes(path, self.to_bytes())

    @classmethod
    def load(cls, path: str) -> DriverGP:
        return cls.from_bytes(gp_io.read_bytes(path))


def load_any(path: str) -> ArcLengthGP | DriverGP:
    """Load whichever fit a GP file holds."""
    arrays, meta = gp_io.unpack(gp_io.read_bytes(path))
    del arrays
    if meta.get("kind") == "DriverGP":
        return DriverGP.load(path)
    return ArcLengthGP.load(path)
