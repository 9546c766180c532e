"""Where a driver's track position leaves the expert's band: the D-in-band measure split by
the kind of road section.

The heteroscedastic band is narrow where the expert holds a lane (σ ≈ 0.12-0.15 m, a band
of ±0.3-0.4 m) and wide through lane changes, where the expert's timing varies. One number
for the whole lap cannot say whether a driver misses by holding its lane off-centre, by
weaving in it, or by changing lanes at another time. Split by section, each row says how
much of the lap the section is, how often the driver is outside the band there, and the
driver's deviation from the expert's mean: its mean (an offset held in the lane) and its
spread (weaving, and round-to-round variation).

Sections, from the expert's band alone (so every driver is split at the same stations):
- `settled right lane`: σ below `SETTLED_STD_M` and the mean right of `LANE_SIDE_M`;
- `settled left lane`: the same, left of −`LANE_SIDE_M`;
- `lane change`: everything else (a wide band, or a mean between the lanes).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from workers.gp.estimator import BAND_Z_99

SETTLED_STD_M = 0.2  # the expert's σ of D below this: it holds its lane there
LANE_SIDE_M = 1.5  # |mean D| beyond this: inside a lane (the lanes' centres are at ±3 m)
SECTIONS: tuple[str, ...] = ("settled right lane", "settled left lane", "lane change", "all")


@dataclass(frozen=True)
class SectionMisses:
    """A driver's points in one kind of section against the band.

    `share`: of the driver's points; `out_of_band`: of the section's points;
    `share_of_misses`: of all the driver's points outside the band; `mean_dev_m` and
    `std_dev_m`: of D − the expert's mean (m; + is right); `band_std_m`: the expert's mean
    σ there. NaN where the driver has no point in the section."""

    section: str
    points: int
    share: float
    out_of_band: float
    share_of_misses: float
    mean_dev_m: float
    std_dev_m: float
    band_std_m: float

    def to_dict(self) -> dict[str, float | int | str | None]:
        """For JSON: NaN (no point in the section) becomes None."""
        return {k: None if isinstance(v, float) and v != v else v for k, v in asdict(self).items()}


def sections(mean_m: np.ndarray, std_m: np.ndarray) -> np.ndarray:
    """The section name (of SECTIONS, without "all") of each point, from the expert's mean
    and σ of D at the point's station."""
    mean = np.asarray(mean_m, dtype=np.float64)
    settled = np.asarray(std_m, dtype=np.float64) < SETTLED_STD_M
    out = np.full(mean.shape, "lane change", dtype=object)
    out[settled & (mean > LANE_SIDE_M)] = "settled right lane"
    out[settled & (mean < -LANE_SIDE_M)] = "settled left lane"
    return out


def band_misses(
    d_m: np.ndarray, mean_m: np.ndarray, std_m: np.ndarray, z: float = BAND_Z_99
) -> list[SectionMisses]:
    """One row per SECTIONS entry for a driver's D (`d_m`) against the band mean ± z·σ
    given at the same points (`mean_m`, `std_m`)."""
    d = np.asarray(d_m, dtype=np.float64)
    mean = np.asarray(mean_m, dtype=np.float64)
    std = np.asarray(std_m, dtype=np.float64)
    if not d.shape == mean.shape == std.shape:
        raise ValueError(f"D {d.shape}, mean {mean.shape} and σ {std.shape} must match")
    dev = d - mean
    out = np.abs(dev) > z * std
    kind = sections(mean, std)
    n, misses = d.size, int(out.sum())
    nan = float("nan")
    rows = []
    for name in SECTIONS:
        sel = np.ones(n, dtype=bool) if name == "all" else kind == name
        k = int(sel.sum())
        rows.append(SectionMisses(
            section=name, points=k, share=k / n if n else nan,
            out_of_band=float(out[sel].mean()) if k else nan,
            share_of_misses=float(out[sel].sum() / misses) if misses else nan,
            mean_dev_m=float(dev[sel].mean()) if k else nan,
            std_dev_m=float(dev[sel].std()) if k else nan,
            band_std_m=float(std[sel].mean()) if k else nan,
        ))  # fmt: skip
    return rows
