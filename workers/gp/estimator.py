"""`ArcLengthGP`: one variable (D or V) of many rounds as a GP over arc length on a closed track.

The paper's model (Methods C): a rational quadratic kernel plus white noise whose
hyperparameters maximise the log marginal likelihood, then the noise raised until the
demonstrated points lie inside the 99 % band mean ± 2.576 σ. Computed here in linear time:

1. points are grouped onto a common 2 m grid (exact factorised LML, `grouped.py`);
2. hyperparameters maximise a block-conditional LML over ~300 m windows (`windows.py`) with
   L-BFGS-B on analytic gradients;
3. the latent mean and variance come from each window's exact GP, cross-faded, on a 1 m grid;
4. the noise inflation κ ≥ 1 is the closed-form quantile that puts `coverage_target` of the
   fitted points inside mean ± z·sqrt(σ_f² + κ σ_n² h).

`predict(s)` interpolates the 1 m grid linearly (mean and variance, periodic across the
seam); the band and the coverage are computed with exactly that interpolation, so the
coverage the fit reports is the coverage `predict` gives.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.optimize import minimize
from sklearn.base import BaseEstimator
from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel
from sklearn.utils.validation import check_is_fitted

from workers.errors import UserError
from workers.gp import io as gp_io
from workers.gp.grouped import GroupedData, blocks_lml, group_onto_grid, within_node_lml
from workers.gp.progress import Progress, scaled
from workers.gp.threads import single_blas_thread
from workers.gp.windows import WindowLayout, lml_blocks, make_layout, predict_blended

BAND_Z_99 = 2.576  # two-sided 99 % quantile of the standard normal
NoiseModel = Literal["homoscedastic", "heteroscedastic"]
_STATE_ARRAYS = (
    "grid_s_m_",
    "mean_",
    "std_",
    "latent_var_",
    "noise_shape_",
    "theta_",
    "group_x_m_",
    "group_count_",
    "group_mean_",
    "group_sumsq_",
    "group_h_",
)
_POINT_ARRAYS = ("points_s_m_", "points_y_", "points_round_")
_STATE_SCALARS = (
    "y_mean_",
    "y_std_",
    "group_step_m_",
    "noise_inflation_",
    "coverage_",
    "log_marginal_likelihood_value_",
    "noise_corr_m_",
    "n_points_",
    "n_rounds_",
)


class ArcLengthGP(BaseEstimator):
    """GP of one variable over the station s in [0, track_length_m) of a closed track.

    Parameters are the kernel's initial values and bounds (scikit-learn's
    `C * RationalQuadratic + WhiteKernel` on normalised targets, as `normalize_y=True`), the
    noise model, the grids and the window sizes. Learned attributes end in `_`:
    `grid_s_m_` (the evaluation grid, G points), `mean_`, `std_` (predictive, inflated so that
    ±2.576·std_ holds >= 99 % of the fitted points), `latent_var_`, `coverage_`,
    `noise_inflation_`, `constant_`, `length_scale_m_`, `alpha_`, `noise_level_` (σ_n² in the
    variable's units², before inflation), `kernel_` (scikit-learn kernel, normalised units) and
    the fitted points `points_s_m_`, `points_y_`, `points_round_` (kept for plots and
    similarity; `keep_points=False` drops them).
    """

    def __init__(
        self,
        track_length_m: float,
        *,
        name: str = "y",
        constant: float = 1.0,
        length_scale_m: float = 50.0,
        alpha: float = 1.0,
        noise_level: float = 0.1,
        constant_bounds: tuple[float, float] = (1e-3, 1e3),
        length_scale_bounds_m: tuple[float, float] = (1.0, 1e4),
        alpha_bounds: tuple[float, float] = (1e-3, 1e3),
        noise_level_bounds: tuple[float, float] = (1e-6, 10.0),
        noise: NoiseModel = "homoscedastic",
        periodic: bool = True,
        coverage_target: float = 0.99,
        band_z: float = BAND_Z_99,
        grid_step_m: float = 1.0,
        group_step_m: float = 2.0,
        window_m: float = 300.0,
        margin_m: float = 100.0,
        lml_margin_m: float = 50.0,
        blend_m: float = 50.0,
        hetero_smooth_m: float = 10.0,
        optimize: bool = True,
        min_rounds: int = 2,
        min_points: int = 20,
        keep_points: bool = True,
    ) -> None:
        self.track_length_m = track_length_m
        self.name = name
        self.constant = constant
        self.length_scale_m = length_scale_m
        self.alpha = alpha
        self.noise_level = noise_level
        self.constant_bounds = constant_bounds
        self.length_scale_bounds_m = length_scale_bounds_m
        self.alpha_bounds = alpha_bounds
        self.noise_level_bounds = noise_level_bounds
        self.noise = noise
        self.periodic = periodic
        self.coverage_target = coverage_target
        self.band_z = band_z
        self.grid_step_m = grid_step_m
        self.group_step_m = group_step_m
        self.window_m = window_m
        self.margin_m = margin_m
        self.lml_margin_m = lml_margin_m
        self.blend_m = blend_m
        self.hetero_smooth_m = hetero_smooth_m
        self.optimize = optimize
        self.min_rounds = min_rounds
        self.min_points = min_points
        self.keep_points = keep_points

    # ------------------------------------------------------------------ fitting
    def _validate(
        self, s_m: np.ndarray, y: np.ndarray, round_ids: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.track_length_m or self.track_length_m <= 0:
            raise UserError(f"track_length_m must be positive, got {self.track_length_m}")
        if self.noise not in ("homoscedastic", "heteroscedastic"):
            raise UserError(
                f"noise={self.noise!r}: choose 'homoscedastic' (the paper) or 'heteroscedastic'"
            )
        s = np.asarray(s_m, dtype=np.float64).ravel()
        yy = np.asarray(y, dtype=np.float64).ravel()
        rr = np.asarray(round_ids).ravel()
        if not (s.size == yy.size == rr.size):
            raise UserError(
                f"s_m, y and round_ids need the same length, got {s.size}, {yy.size}, {rr.size}"
            )
        ok = np.isfinite(s) & np.isfinite(yy)
        s, yy, rr = s[ok], yy[ok], rr[ok]
        length = float(self.track_length_m)
        if self.periodic:
            s = np.mod(s, length)
        elif s.size and (s.min() < 0 or s.max() > length):
            raise UserError(
                f"stations must lie in [0, {length}] m for an open stretch; "
                "shift them or pass periodic=True"
            )
        n_rounds = int(np.unique(rr).size)
        if n_rounds < self.min_rounds:
            raise UserError(
                f"{self.name}: {n_rounds} round(s) of data; a GP of lap-to-lap variability needs "
                f"at least {self.min_rounds} non-practice rounds: record more rounds"
            )
        if s.size < self.min_points:
            raise UserError(
                f"{self.name}: only {s.size} finite points; at least {self.min_points} are "
                "needed: record longer or more rounds"
            )
        if float(np.std(yy)) == 0.0:
            raise UserError(f"{self.name}: all values are equal; nothing to model")
        return s, yy, rr

    def _log_bounds(self) -> list[tuple[float, float]]:
        return [
            (math.log(self.constant_bounds[0]), math.log(self.constant_bounds[1])),
            (math.log(self.length_scale_bounds_m[0]), math.log(self.length_scale_bounds_m[1])),
            (math.log(self.alpha_bounds[0]), math.log(self.alpha_bounds[1])),
            (math.log(self.noise_level_bounds[0]), math.log(self.noise_level_bounds[1])),
        ]

    def layout(self) -> WindowLayout:
        """The window layout this estimator's parameters define."""
        return make_layout(
            float(self.track_length_m),
            bool(self.periodic),
            float(self.window_m),
            float(self.margin_m),
            float(self.lml_margin_m),
            float(self.blend_m),
        )

    def _noise_shape(self, data: GroupedData, step: float) -> np.ndarray:
        """Heteroscedastic h_j: pooled round-to-round variance, smoothed along s, mean 1."""
        length = float(self.track_length_m)
        n_nodes = round(length / step) + (0 if self.periodic else 1)
        node = np.rint(data.x_m / step).astype(np.int64)
        sumsq = np.zeros(n_nodes)
        dof = np.zeros(n_nodes)
        sumsq[node] = data.sumsq
        dof[node] = data.count - 1.0
        sigma_nodes = max(self.hetero_smooth_m / step, 0.5)
        mode = "wrap" if self.periodic else "nearest"
        num = gaussian_filter1d(sumsq, sigma_nodes, mode=mode)
        den = gaussian_filter1d(dof, sigma_nodes, mode=mode)
        pooled = np.where(den > 1e-9, num / np.maximum(den, 1e-9), np.nan)
        if not np.isfinite(pooled).any():
            raise UserError(
                f"{self.name}: no grid node holds two rounds; the heteroscedastic noise needs "
                "overlapping rounds (use noise='homoscedastic' or record more rounds)"
            )
        fill = float(np.nanmedian(pooled))
        pooled = np.where(np.isfinite(pooled), pooled, fill)
        # A floor keeps nodes where every round agreed from claiming near-zero noise.
        pooled = np.maximum(pooled, 0.02 * fill + 1e-12)
        h = pooled[node]
        return h / float(np.mean(h))

    def fit(
        self,
        s_m: np.ndarray,
        y: np.ndarray,
        round_ids: np.ndarray,
        progress: Progress | None = None,
    ) -> ArcLengthGP:
        """Fit to points (station in the lap, value, round id) of several rounds."""
        with single_blas_thread():
            return self._fit(s_m, y, round_ids, progress)

    def _fit(
        self,
        s_m: np.ndarray,
        y: np.ndarray,
        round_ids: np.ndarray,
        progress: Progress | None,
    ) -> ArcLengthGP:
        s, yy, rr = self._validate(s_m, y, round_ids)
        if progress:
            progress(0.0, f"{self.name}: grouping {s.size} points")
        length = float(self.track_length_m)
        y_mean = float(np.mean(yy))
        y_std = float(np.std(yy))
        z = (yy - y_mean) / y_std
        data, step = group_onto_grid(s, z, self.group_step_m, length, bool(self.periodic))
        if self.noise == "heteroscedastic":
            data = GroupedData(
                data.x_m, data.count, data.mean, data.sumsq, self._noise_shape(data, step)
            )
        layout = self.layout()
        theta0 = np.log([self.constant, self.length_scale_m, self.alpha, self.noise_level])
        blocks = lml_blocks(layout, data)

        def neg_lml(theta: np.ndarray) -> tuple[float, np.ndarray]:
            value, grad = blocks_lml(blocks, theta)
            w_value, w_grad = within_node_lml(data, theta)
            grad = grad.copy()
            grad[3] += w_grad
            return -(value + w_value), -grad

        if self.optimize:
            opt_progress = scaled(progress, 0.05, 0.7, f"{self.name}: ")
            n_eval = [0]

            def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
                n_eval[0] += 1
                if opt_progress is not None:
                    # L-BFGS-B needs tens of evaluations here; the bar saturates gently.
                    opt_progress(1.0 - 1.0 / (1.0 + n_eval[0] / 15.0), "optimising LML")
                return neg_lml(theta)

            result = minimize(
                objective, theta0, jac=True, method="L-BFGS-B", bounds=self._log_bounds()
            )
            theta = np.asarray(result.x, dtype=np.float64)
        else:
            theta = np.clip(theta0, *np.asarray(self._log_bounds()).T)
        lml_value = -neg_lml(theta)[0]

        grid = self._eval_grid()
        latent_mean, latent_var = predict_blended(
            layout, data, theta, grid, scaled(progress, 0.7, 0.95, f"{self.name}: predicting ")
        )
        if self.noise == "heteroscedastic":
            h_grid = self._interp(data.x_m, data.h, grid)
        else:
            h_grid = np.ones(grid.size)

        self.theta_ = theta
        self.y_mean_ = y_mean
        self.y_std_ = y_std
        self.group_step_m_ = step
        self.group_x_m_ = data.x_m
        self.group_count_ = data.count
        self.group_mean_ = data.mean
        self.group_sumsq_ = data.sumsq
        self.group_h_ = data.h
        self.grid_s_m_ = grid
        self.mean_ = y_mean + y_std * latent_mean
        self.latent_var_ = y_std * y_std * latent_var
        self.noise_shape_ = h_grid
        self.log_marginal_likelihood_value_ = float(lml_value)
        self.n_points_ = int(s.size)
        self.n_rounds_ = int(np.unique(rr).size)
        self.noise_inflation_ = 1.0
        self._inflate_noise(s, yy)
        self.std_ = np.sqrt(self.latent_var_ + self._noise_var() * self.noise_shape_)
        self.points_s_m_ = s if self.keep_points else np.zeros(0)
        self.points_y_ = yy if self.keep_points else np.zeros(0)
        self.points_round_ = rr.astype(np.int64) if self.keep_points else np.zeros(0, np.int64)
        from workers.gp.sampling import residual_correlation_length

        self.noise_corr_m_ = residual_correlation_length(self, s, yy, rr)
        if progress:
            progress(1.0, f"{self.name}: coverage {self.coverage_:.4f}")
        return self

    def _eval_grid(self) -> np.ndarray:
        length = float(self.track_length_m)
        if self.periodic:
            n = max(1, round(length / self.grid_step_m))
            return np.arange(n) * (length / n)
        n = max(1, round(length / self.grid_step_m)) + 1
        return np.linspace(0.0, length, n)

    def _interp(self, xp: np.ndarray, fp: np.ndarray, x: np.ndarray) -> np.ndarray:
        if self.periodic:
            return np.interp(x, xp, fp, period=float(self.track_length_m))
        return np.interp(x, xp, fp)

    def _noise_var(self) -> float:
        """σ_n² · κ in the variable's units² (multiply by the noise shape h(s))."""
        return float(np.exp(self.theta_[3])) * self.y_std_**2 * self.noise_inflation_

    def _inflate_noise(self, s: np.ndarray, y: np.ndarray) -> None:
        """Smallest κ >= 1 with coverage_target of the points inside mean ± z·sqrt(vf + κσ²h)."""
        z = float(self.band_z)
        mu = self._interp(self.grid_s_m_, self.mean_, s)
        vf = self._interp(self.grid_s_m_, self.latent_var_, s)
        h = self._interp(self.grid_s_m_, self.noise_shape_, s)
        base = float(np.exp(self.theta_[3])) * self.y_std_**2
        need = ((y - mu) / z) ** 2 - vf
        kappa_i = np.sort(need / (base * h))
        k = max(0, min(kappa_i.size - 1, math.ceil(self.coverage_target * kappa_i.size) - 1))
        kappa = max(1.0, float(kappa_i[k]))
        # Float rounding at the boundary point: nudge until the count is reached.
        for _ in range(60):
            inside = np.abs(y - mu) <= z * np.sqrt(vf + kappa * base * h)
            if inside.mean() >= self.coverage_target:
                break
            kappa *= 1.0 + 1e-9
        self.noise_inflation_ = kappa
        self.coverage_ = float(inside.mean())

    # --------------------------------------------------------------- predicting
    def predict(
        self, s_m: np.ndarray | float, return_latent: bool = False, inflated: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """(mean, std) at stations, interpolated linearly from the 1 m grid (periodic).

        std is the predictive (inflated) standard deviation of a new point; with
        `return_latent=True` it is the latent function's posterior std instead, and with
        `inflated=False` the predictive std at the LML-optimal noise (what an exact
        scikit-learn GP with a WhiteKernel reports).
        """
        check_is_fitted(self, "mean_")
        s = np.atleast_1d(np.asarray(s_m, dtype=np.float64))
        if not self.periodic and s.size and (s.min() < 0 or s.max() > self.track_length_m):
            raise UserError(f"stations must lie in [0, {self.track_length_m}] m")
        mean = self._interp(self.grid_s_m_, self.mean_, s)
        var = self._interp(self.grid_s_m_, self.latent_var_, s)
        if not return_latent:
            noise = self._noise_var() if inflated else self.noise_level_
            var = var + noise * self._interp(self.grid_s_m_, self.noise_shape_, s)
        return mean, np.sqrt(var)

    def band(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper edge of the 99 % band on the grid."""
        check_is_fitted(self, "mean_")
        half = float(self.band_z) * self.std_
        return self.mean_ - half, self.mean_ + half

    def sample_paths(
        self,
        n: int = 100,
        seed: int = 0,
        kind: Literal["predictive", "latent"] = "predictive",
        progress: Progress | None = None,
    ) -> np.ndarray:
        """(n, G) paths on the grid, each entirely inside the 99 % band (see `sampling.py`)."""
        check_is_fitted(self, "mean_")
        from workers.gp.sampling import draw_bounded_paths

        with single_blas_thread():
            return draw_bounded_paths(self, n=n, seed=seed, kind=kind, progress=progress)

    # ------------------------------------------------------------ attributes
    @property
    def constant_(self) -> float:
        return float(np.exp(self.theta_[0]))

    @property
    def length_scale_m_(self) -> float:
        return float(np.exp(self.theta_[1]))

    @property
    def alpha_(self) -> float:
        return float(np.exp(self.theta_[2]))

    @property
    def noise_level_(self) -> float:
        """σ_n² in the variable's units² (the LML optimum, before the 99 % inflation)."""
        return float(np.exp(self.theta_[3])) * self.y_std_**2

    @property
    def kernel_(self) -> Any:
        """The fitted scikit-learn kernel, in normalised units like `normalize_y=True`."""
        c, ell, alpha, noise = np.exp(self.theta_)
        return ConstantKernel(c) * RationalQuadratic(length_scale=ell, alpha=alpha) + WhiteKernel(
            noise
        )

    def grouped_data(self) -> GroupedData:
        check_is_fitted(self, "mean_")
        return GroupedData(
            self.group_x_m_, self.group_count_, self.group_mean_, self.group_sumsq_, self.group_h_
        )

    def summary(self) -> dict[str, float | int | str]:
        check_is_fitted(self, "mean_")
        return {
            "name": self.name,
            "noise": self.noise,
            "n_points": self.n_points_,
            "n_rounds": self.n_rounds_,
            "constant": self.constant_,
            "length_scale_m": self.length_scale_m_,
            "alpha": self.alpha_,
            "noise_level": self.noise_level_,
            "noise_inflation": self.noise_inflation_,
            "coverage": self.coverage_,
            "median_band_halfwidth": float(np.median(self.band_z * self.std_)),
            "log_marginal_likelihood": self.log_marginal_likelihood_value_,
        }

    # ------------------------------------------------------------------ storage
    def _state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        check_is_fitted(self, "mean_")
        arrays = {k: np.asarray(getattr(self, k)) for k in _STATE_ARRAYS + _POINT_ARRAYS}
        params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.get_params().items()}
        scalars = {k: getattr(self, k) for k in _STATE_SCALARS}
        return arrays, {"kind": "ArcLengthGP", "params": params, "state": scalars}

    @classmethod
    def _from_state(cls, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> ArcLengthGP:
        params = {k: (tuple(v) if isinstance(v, list) else v) for k, v in meta["params"].items()}
        gp = cls(**params)
        for k in _STATE_ARRAYS + _POINT_ARRAYS:
            setattr(gp, k, arrays[k])
        for k, v in meta["state"].items():
            setattr(gp, k, v)
        return gp

    def to_bytes(self) -> bytes:
        arrays, meta = self._state()
        return gp_io.pack(arrays, meta)

    @classmethod
    def from_bytes(cls, data: bytes) -> ArcLengthGP:
        arrays, meta = gp_io.unpack(data)
        if meta.get("kind") != "ArcLengthGP":
            raise UserError(f"this GP file holds a {meta.get('kind')}, not an ArcLengthGP")
        return cls._from_state(arrays, meta)

    def save(self, path: str) -> None:
        gp_io.write_bytes(path, self.to_bytes())

    @classmethod
    def load(cls, path: str) -> ArcLengthGP:
        return cls.from_bytes(gp_io.read_bytes(path))
