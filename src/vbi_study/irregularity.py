"""Vertical surface irregularity profiles ``r(x)`` (downward departure from the mean profile).

Each profile returns ``r, r', r''`` at positions ``x`` [m] along the track (``x = 0`` at the
left support; negative ``x`` is the approach).  The wheelset constraint (Eqs. 2–4) uses all
three, so sampled profiles are interpolated with a cubic spline whose first and second
derivatives are those of the same spline (consistent ``r'`` and ``r''``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validate import finite, positive


@dataclass(frozen=True)
class Smooth:
    """A perfectly smooth surface, ``r = 0``."""

    def evaluate(self, x):
        z = np.zeros_like(np.asarray(x, dtype=float))
        return z, z, z

    @property
    def shortest_wavelength(self) -> float:
        return np.inf


@dataclass(frozen=True)
class CosineDip:
    """Isolated dip of Eq. (52): ``r = a/2 (1 - cos(2 pi (x - x0) / la))`` on ``|x - xc| <= la/2``.

    Parameters
    ----------
    depth : float
        Maximum depth ``a`` [m] (downward positive).
    length : float
        Length ``la`` [m].
    position : float
        Position ``xc`` [m] of the deepest point, measured from the left support.
    """

    depth: float
    length: float
    position: float

    def __post_init__(self):
        finite("irregularity.depth", self.depth)
        positive("irregularity.length", self.length)
        finite("irregularity.position", self.position)

    def evaluate(self, x):
        x = np.asarray(x, dtype=float)
        k = 2.0 * np.pi / self.length
        xi = x - (self.position - 0.5 * self.length)
        inside = (xi >= 0.0) & (xi <= self.length)
        a = self.depth
        r = np.where(inside, 0.5 * a * (1.0 - np.cos(k * xi)), 0.0)
        r1 = np.where(inside, 0.5 * a * k * np.sin(k * xi), 0.0)
        r2 = np.where(inside, 0.5 * a * k * k * np.cos(k * xi), 0.0)
        return r, r1, r2

    @property
    def shortest_wavelength(self) -> float:
        return self.length


@dataclass(frozen=True, eq=False)
class SampledProfile:
    """Any profile sampled at increasing positions ``x`` [m] with values ``r`` [m].

    Interpolated by a not-a-knot cubic spline (scipy); zero outside the sampled range.
    ``seed`` and ``label`` are carried for provenance only.
    """

    x: np.ndarray
    r: np.ndarray
    label: str = "sampled"
    seed: int | None = None
    _spline: object = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        from scipy.interpolate import CubicSpline

        x = np.asarray(self.x, dtype=float)
        r = np.asarray(self.r, dtype=float)
        if x.ndim != 1 or x.shape != r.shape or x.size < 4:
            raise ValueError("irregularity.profile needs matching 1-D x and r with at least 4 samples")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
            raise ValueError("irregularity.profile must be finite")
        if np.any(np.diff(x) <= 0):
            raise ValueError("irregularity.profile x must be strictly increasing")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "r", r)
        object.__setattr__(self, "_spline", CubicSpline(x, r))

    def evaluate(self, x):
        """r, r' and r'' of the spline (piecewise cubic, so r'' is continuous)."""
        x = np.asarray(x, dtype=float)
        knots = self.x
        c = self._spline.c  # (4, m): r = c0 d^3 + c1 d^2 + c2 d + c3 on [x_i, x_i+1]
        inside = (x >= knots[0]) & (x <= knots[-1])
        i = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
        d = np.where(inside, x - knots[i], 0.0)
        c0, c1, c2, c3 = c[0, i], c[1, i], c[2, i], c[3, i]
        r = ((c0 * d + c1) * d + c2) * d + c3
        r1 = (3.0 * c0 * d + 2.0 * c1) * d + c2
        r2 = 6.0 * c0 * d + 2.0 * c1
        return np.where(inside, r, 0.0), np.where(inside, r1, 0.0), np.where(inside, r2, 0.0)

    @property
    def shortest_wavelength(self) -> float:
        """Twice the sampling step (the Nyquist wavelength) [m]."""
        return 2.0 * float(np.min(np.diff(self.x)))
