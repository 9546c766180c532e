"""GP fits of driving over arc length: 99 % band, bounded sample paths, similarity."""

from workers.gp.estimator import ArcLengthGP

__all__ = ["ArcLengthGP"]
