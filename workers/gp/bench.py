"""Benchmark of the GP fits: `python -m workers.gp.bench` (the last line is one JSON object).

1. fit time of D and V for the default expert (8 rounds, 4.7 km);
2. a 1.2 km stretch where exact scikit-learn is feasible: this fit vs exact
   `GaussianProcessRegressor` on the same points (max |Δmean|, max relative |Δσ| of the
   uninflated predictive σ on the 1 m grid, time ratio). The exact part is bounded by
   subsampling the stretch to `--exact-points` points (3,000 by default, both fits see the
   same points): exact scikit-learn is cubic and takes minutes there on our 2-core machine
   (one BLAS thread for both fits by default: on a shared 2-core machine BLAS threads made
   the exact fit slower, not faster);
3. fit time at 1x, 2x and 4x track length (the expert's rounds tiled);
4. coverage of the 99 % band and the time to draw 100 bounded sample paths of D and V.

`segment_max_abs_dmean` is D's (m); V's (km/h) is the extra key
`segment_max_abs_dmean_V_kmh`; `segment_max_rel_dsigma` is the worse of D and V.

Goals (issue 4): D and V in <= 5 s; >= 100x faster than exact with max |Δmean| <= 0.05 m
(0.2 km/h) and max relative |Δσ| <= 2 %; 4x length <= 5x time; coverage >= 99.0 %.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from dataclasses import dataclass

import numpy as np

from workers.gp.driver import DriverGP
from workers.gp.estimator import ArcLengthGP
from workers.gp.threads import single_blas_thread

STRETCH_M = 1200.0


@dataclass
class Rounds:
    """Points of several rounds on a closed track (or an open stretch)."""

    length_m: float
    s_m: np.ndarray
    D_m: np.ndarray
    V_kmh: np.ndarray
    round_ids: np.ndarray
    label: str

    def stretch(self, start_m: float, end_m: float) -> Rounds:
        keep = (self.s_m >= start_m) & (self.s_m < end_m)
        return Rounds(
            end_m - start_m,
            self.s_m[keep] - start_m,
            self.D_m[keep],
            self.V_kmh[keep],
            self.round_ids[keep],
            self.label,
        )

    def tiled(self, copies: int) -> Rounds:
        offsets = np.concatenate([np.full(self.s_m.size, k * self.length_m) for k in range(copies)])
        return Rounds(
            self.length_m * copies,
            np.tile(self.s_m, copies) + offsets,
            np.tile(self.D_m, copies),
            np.tile(self.V_kmh, copies),
            np.tile(self.round_ids, copies),
            self.label,
        )


def load_rounds(seed: int) -> Rounds:
    """The recorded rounds of the default synthetic expert (workers.human's participants
    driving the simulator; the steadiest one), on the `paper` track."""
    from workers.pipeline.expert import expert_drives, track_length_m

    drives = [d for d in expert_drives(seed=seed) if not d.practice]
    length = track_length_m(drives[0].track)
    return Rounds(
        length,
        np.concatenate([d.station_in_lap(length) for d in drives]),
        np.concatenate([d.samples["D_m"] for d in drives]),
        np.concatenate([d.samples["V_kmh"] for d in drives]),
        np.concatenate([np.full(len(d), i) for i, d in enumerate(drives)]),
        f"workers.human default expert ({drives[0].driver}, synthetic driver model, "
        f"{len(drives)} rounds on {drives[0].track})",
    )


def fit_dv(rounds: Rounds) -> tuple[DriverGP, float]:
    t0 = time.perf_counter()
    # The paper's single-noise model: what the exact scikit-learn comparison fits too.
    fit = DriverGP(rounds.length_m, noise="homoscedastic").fit_arrays(
        rounds.s_m, rounds.D_m, rounds.V_kmh, rounds.round_ids
    )
    return fit, time.perf_counter() - t0


def exact_comparison(
    rounds: Rounds,
    n_points: int,
    seed: int,
    variables: list[str],
    exact_single_thread: bool = True,
) -> dict[str, dict[str, float]]:
    """This fit vs exact scikit-learn on the same (subsampled) points of an open stretch."""
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, RationalQuadratic, WhiteKernel

    rng = np.random.default_rng(seed)
    n = min(n_points, rounds.s_m.size)
    idx = np.sort(rng.choice(rounds.s_m.size, n, replace=False))
    s, rid = rounds.s_m[idx], rounds.round_ids[idx]
    out: dict[str, dict[str, float]] = {}
    for name in variables:
        y = (rounds.D_m if name == "D" else rounds.V_kmh)[idx]
        fast = ArcLengthGP(rounds.length_m, name=name, periodic=False)
        t0 = time.perf_counter()
        fast.fit(s, y, rid)
        t_fast = time.perf_counter() - t0
        # The same kernel, initial values and bounds as ArcLengthGP's defaults.
        kernel = ConstantKernel(fast.constant, fast.constant_bounds) * RationalQuadratic(
            length_scale=fast.length_scale_m,
            alpha=fast.alpha,
            length_scale_bounds=fast.length_scale_bounds_m,
            alpha_bounds=fast.alpha_bounds,
        ) + WhiteKernel(fast.noise_level, fast.noise_level_bounds)
        exact = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=0)
        t0 = time.perf_counter()
        # Both fits under the same BLAS thread setting (apples to apples; `--exact-threads`).
        with single_blas_thread() if exact_single_thread else contextlib.nullcontext():
            exact.fit(s[:, None], y)
        t_exact = time.perf_counter() - t0
        grid = fast.grid_s_m_
        m_exact, sd_exact = exact.predict(grid[:, None], return_std=True)
        m_fast, sd_fast = fast.predict(grid, inflated=False)
        out[name] = {
            "points": float(n),
            "fit_seconds": t_fast,
            "exact_seconds": t_exact,
            "max_abs_dmean": float(np.max(np.abs(m_fast - m_exact))),
            "max_rel_dsigma": float(np.max(np.abs(sd_fast - sd_exact) / sd_exact)),
            "length_scale_m": fast.length_scale_m_,
            "exact_length_scale_m": float(exact.kernel_.k1.k2.length_scale),
        }
        print(
            f"  {name}: {n} points, this fit {t_fast:.2f} s, exact scikit-learn {t_exact:.1f} s "
            f"({t_exact / t_fast:.0f}x), max |Δmean| {out[name]['max_abs_dmean']:.4f}, "
            f"max rel |Δσ| {100 * out[name]['max_rel_dsigma']:.2f} %, length scale "
            f"{fast.length_scale_m_:.1f} m vs {out[name]['exact_length_scale_m']:.1f} m"
        )
        sys.stdout.flush()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m workers.gp.bench", description=__doc__)
    parser.add_argument("--seed", type=int, default=0, help="seed of the synthetic expert")
    parser.add_argument(
        "--exact-points", type=int, default=3000, help="points of the exact comparison"
    )
    parser.add_argument("--exact-vars", default="D,V", help="variables compared with exact")
    parser.add_argument(
        "--exact-threads",
        choices=("one", "default"),
        default="one",
        help="BLAS threads of the exact fit: one like this fit (default) or BLAS's default",
    )
    parser.add_argument("--skip-exact", action="store_true", help="leave out part 2")
    parser.add_argument("--repeats", type=int, default=3, help="timings are the best of these")
    args = parser.parse_args(argv)

    rounds = load_rounds(args.seed)
    print(f"data: {rounds.label}: {rounds.s_m.size} points, track {rounds.length_m:.0f} m")

    print("1. fit D and V of the default expert")
    times = []
    for _ in range(args.repeats):
        fit, dt = fit_dv(rounds)
        times.append(dt)
    fit_seconds = min(times)
    for name, gp in fit.fits().items():
        s = gp.summary()
        print(
            f"  {name}: length scale {s['length_scale_m']:.1f} m, alpha {s['alpha']:.2f}, "
            f"noise inflation {s['noise_inflation']:.2f}, coverage {100 * s['coverage']:.2f} %"
        )
    print(f"  D+V fit: {fit_seconds:.2f} s (best of {args.repeats}: {np.round(times, 2)})")

    result: dict[str, float | None] = {"fit_seconds_DV": fit_seconds}
    if args.skip_exact:
        result.update(
            segment_speedup_vs_exact=None, segment_max_abs_dmean=None, segment_max_rel_dsigma=None
        )
    else:
        print(f"2. {STRETCH_M:.0f} m stretch vs exact scikit-learn (subsampled to bound it)")
        variables = [v.strip() for v in args.exact_vars.split(",") if v.strip()]
        cmp_ = exact_comparison(
            rounds.stretch(0.0, STRETCH_M),
            args.exact_points,
            args.seed,
            variables,
            exact_single_thread=args.exact_threads == "one",
        )
        result["segment_speedup_vs_exact"] = sum(c["exact_seconds"] for c in cmp_.values()) / sum(
            c["fit_seconds"] for c in cmp_.values()
        )
        result["segment_max_abs_dmean"] = cmp_["D"]["max_abs_dmean"] if "D" in cmp_ else None
        result["segment_max_abs_dmean_V_kmh"] = cmp_["V"]["max_abs_dmean"] if "V" in cmp_ else None
        result["segment_max_rel_dsigma"] = max(c["max_rel_dsigma"] for c in cmp_.values())

    print("3. scaling with track length (rounds tiled)")
    scale_times = {}
    for copies in (1, 2, 4):
        longer = rounds.tiled(copies)
        scale_times[copies] = min(fit_dv(longer)[1] for _ in range(args.repeats))
        print(f"  {copies}x ({longer.length_m / 1000:.1f} km): {scale_times[copies]:.2f} s")
    result["time_ratio_4x_over_1x"] = scale_times[4] / scale_times[1]

    print("4. coverage and 100 bounded sample paths")
    result["coverage"] = min(fit.D_.coverage_, fit.V_.coverage_)
    sample_times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        d_paths, v_paths = fit.sample_paths(100, seed=args.seed)
        sample_times.append(time.perf_counter() - t0)
    result["sample_seconds"] = min(sample_times)
    for name, gp, paths in (("D", fit.D_, d_paths), ("V", fit.V_, v_paths)):
        lo, hi = gp.band()
        inside = float(np.mean(np.all((paths >= lo) & (paths <= hi), axis=1)))
        print(
            f"  {name}: coverage {100 * gp.coverage_:.2f} %, paths inside the band "
            f"everywhere {100 * inside:.0f} %, sample spread / band σ "
            f"{float(np.median(paths.std(axis=0) / gp.std_)):.2f}"
        )
    print(f"  100 paths of D and V: {result['sample_seconds']:.2f} s")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
