"""GP fits of driving over arc length: 99 % band, bounded sample paths, similarity.

- `ArcLengthGP`: one variable over the station in the lap (scikit-learn style estimator).
- `DriverGP`: the D(s) and V(s) pair of one driver, fitted from `workers.human` drives.
- `compare`: human-likeness of an agent fit along s (`SimilarityResult`).
"""

from workers.gp.driver import DriverGP, load_any
from workers.gp.estimator import BAND_Z_99, ArcLengthGP
from workers.gp.similarity import SimilarityResult, VariableSimilarity, compare

__all__ = [
    "BAND_Z_99",
    "ArcLengthGP",
    "DriverGP",
    "SimilarityResult",
    "VariableSimilarity",
    "compare",
    "load_any",
]
