"""Random vertical track irregularity: spectra and the sum-of-cosines generator.

Spectra (one-sided in the spatial circular frequency ``Omega`` [rad/m]; the variance of the
profile is the integral of ``S`` over ``Omega``), as collected in the project's reference notes
(verify against the sources before design use):

* FRA classes 1-6, ``S(Omega) = k A_v Omega_c^2 / (Omega^2 (Omega^2 + Omega_c^2))`` with
  ``k = 0.25``, ``Omega_c = 0.8245 rad/m`` and ``A_v`` in cm^2 rad/m (converted to m^2 here),
  defined for wavelengths 1.524-304.8 m;
* German high-speed spectra (ORE B176), ``S = A_v Omega_c^2 / ((Omega^2 + Omega_r^2)(Omega^2 +
  Omega_c^2))``, ``Omega_c = 0.8246``, ``Omega_r = 0.0206`` rad/m, ``A_v = 4.032e-7`` (low
  interference) or ``1.080e-6`` (high interference) m rad.

The generator (Shinozuka's spectral representation) sums ``N`` cosines at equally spaced
``Omega_k`` across the band, ``r(x) = sum sqrt(2 S(Omega_k) dOmega) cos(Omega_k x + phi_k)``,
with phases drawn from ``numpy.random.default_rng(seed)``; ``r'`` and ``r''`` are the exact
derivatives of the same sum.  The same seed always gives the same profile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ._validate import InputError, integer_at_least, positive

FRA_AV_CM2 = {1: 1.2107, 2: 1.0181, 3: 0.6816, 4: 0.5376, 5: 0.2095, 6: 0.0339}
FRA_OMEGA_C = 0.8245
FRA_K = 0.25
FRA_BAND = (1.524, 304.8)  # wavelengths [m]
GERMAN_AV = {"german-low": 4.032e-7, "german-high": 1.080e-6}
GERMAN_OMEGA_C = 0.8246
GERMAN_OMEGA_R = 0.0206
GERMAN_BAND = (1.0, 150.0)  # widest of the usual bands (1-80 m, 3-150 m)


@dataclass(frozen=True)
class TrackSpectrum:
    """A vertical-profile PSD: ``name`` is ``fra`` (with ``track_class`` 1-6), ``german-low`` or
    ``german-high``."""

    name: str
    track_class: int | None = None

    def __post_init__(self):
        if self.name == "fra":
            if self.track_class not in FRA_AV_CM2:
                raise InputError("irregularity.class", f"must be an FRA class 1..6, got {self.track_class!r}")
        elif self.name not in GERMAN_AV:
            raise InputError("irregularity.spectrum", f"must be fra, german-low or german-high, got {self.name!r}")

    @property
    def valid_band(self) -> tuple[float, float]:
        """Wavelength range [m] over which the spectrum is defined."""
        return FRA_BAND if self.name == "fra" else GERMAN_BAND

    def __call__(self, omega):
        """PSD [m^2 / (rad/m)] at ``omega`` [rad/m]."""
        w = np.asarray(omega, dtype=float)
        if self.name == "fra":
            av = FRA_AV_CM2[self.track_class] * 1e-4
            return FRA_K * av * FRA_OMEGA_C**2 / (w**2 * (w**2 + FRA_OMEGA_C**2))
        av = GERMAN_AV[self.name]
        return av * GERMAN_OMEGA_C**2 / ((w**2 + GERMAN_OMEGA_R**2) * (w**2 + GERMAN_OMEGA_C**2))

    def variance(self, band) -> float:
        """``integral of S dOmega`` over the wavelength ``band`` [m] (the profile variance)."""
        from scipy.integrate import quad

        lo, hi = 2 * np.pi / band[1], 2 * np.pi / band[0]
        return quad(self, lo, hi, limit=200)[0]


@dataclass(frozen=True, eq=False)
class RandomProfile:
    """A profile drawn from ``spectrum`` over the wavelength ``band`` (min, max) [m] with
    ``components`` cosines and ``seed``.  ``offset`` shifts the profile along the track [m]."""

    spectrum: TrackSpectrum
    band: tuple
    components: int = 2000
    seed: int = 0
    omega: np.ndarray = field(default=None, repr=False)
    amplitude: np.ndarray = field(default=None, repr=False)
    phase: np.ndarray = field(default=None, repr=False)
    _tables: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        lo_w, hi_w = (positive("irregularity.band", b) for b in self.band)
        if not lo_w < hi_w:
            raise InputError("irregularity.band", f"must be [shortest, longest] wavelength, got {list(self.band)}")
        vlo, vhi = self.spectrum.valid_band
        if lo_w < vlo * (1 - 1e-9) or hi_w > vhi * (1 + 1e-9):
            raise InputError("irregularity.band", f"{list(self.band)} m lies outside the {self.spectrum.name} "
                             f"spectrum's range [{vlo}, {vhi}] m")
        n = integer_at_least("irregularity.components", self.components, 1)
        seed = integer_at_least("irregularity.seed", self.seed, 0)
        w_lo, w_hi = 2 * np.pi / hi_w, 2 * np.pi / lo_w
        dw = (w_hi - w_lo) / n
        omega = w_lo + (np.arange(n) + 0.5) * dw
        rng = np.random.default_rng(seed)
        object.__setattr__(self, "band", (lo_w, hi_w))
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "amplitude", np.sqrt(2.0 * self.spectrum(omega) * dw))
        object.__setattr__(self, "phase", rng.uniform(0.0, 2 * np.pi, n))

    @property
    def shortest_wavelength(self) -> float:
        return float(self.band[0])

    @property
    def support_start(self) -> float:
        """The profile is non-zero everywhere (``-inf``)."""
        return -np.inf

    @property
    def target_variance(self) -> float:
        """Variance of the sum of cosines, ``sum a_k^2 / 2`` (the band integral of S, discretised)."""
        return float(np.sum(self.amplitude**2) / 2)

    def evaluate(self, x, chunk: int = 200_000, derivatives: bool = True):
        """r, r' and r'' at x (any shape), summed exactly over the components (r alone with
        derivatives=False)."""
        x = np.asarray(x, dtype=float)
        flat = x.ravel()
        out = [np.empty_like(flat) for _ in range(3 if derivatives else 1)]
        w, a, p = self.omega, self.amplitude, self.phase
        step = max(1, chunk // len(w))
        for i in range(0, flat.size, step):
            arg = np.multiply.outer(flat[i:i + step], w) + p
            c = np.cos(arg)
            out[0][i:i + step] = c @ a
            if derivatives:
                out[1][i:i + step] = -(np.sin(arg) @ (a * w))
                out[2][i:i + step] = -(c @ (a * w * w))
        res = tuple(o.reshape(x.shape) for o in out)
        return res if derivatives else res[0]

    @property
    def std(self) -> float:
        """Standard deviation of the profile [m], ``sqrt(sum a_k^2 / 2)``."""
        return float(np.sqrt(self.target_variance))

    def node_spacing(self) -> float:
        """Default node spacing of :meth:`tabulate` [m]: the shortest wavelength / 32.

        At this spacing the cubic Hermite interpolation of ``r`` is within about 2e-7 of the
        profile's standard deviation (``r'`` and ``r''`` within about 2e-6 and 5e-6 of theirs),
        measured on the FRA and German spectra; :meth:`tabulate` also returns the a-priori bound."""
        return float(self.band[0]) / NODES_PER_WAVELENGTH

    def tabulate(self, x0: float, x1: float, h: float | None = None):
        """The exact sum and its first three derivatives at the nodes ``x0 + i h`` covering
        ``[x0, x1]``, as a :class:`~vbi_study.irregularity.TabulatedProfile`.

        The sum over equally spaced ``Omega_k = w0 + k dOmega`` at equally spaced nodes
        ``x_j = x0 + j h`` is ``Re(exp(i w0 x_j) sum_k b_k exp(i k j dOmega h))``, a chirp-z
        transform computed with FFTs (Bluestein): about ``(N + m) log(N + m)`` operations for
        ``N`` components and ``m`` nodes instead of ``N m``, exact to round-off at the nodes.
        ``error_bound`` is the interpolation bound ``h^4 / 384 * sum a_k Omega_k^4`` on ``r``.
        """
        from .irregularity import TabulatedProfile

        h = float(h or self.node_spacing())
        x0 = math.floor(float(x0) / h) * h  # nodes on one grid i h, whatever the extent asked
        m = max(2, int(np.ceil((float(x1) - x0) / h)) + 1)
        m = -(-m // _NODE_BLOCK) * _NODE_BLOCK  # a few node counts only: chirp filters are reused
        w, a, phi = self.omega, self.amplitude, self.phase
        dw = float(w[1] - w[0]) if len(w) > 1 else 1.0
        k = np.arange(len(w))
        base = a * np.exp(1j * (phi + k * dw * x0))
        b = np.empty((len(w), 4), dtype=complex)
        b[:, 0] = base
        for d in range(1, 4):
            b[:, d] = b[:, d - 1] * (1j * w)
        X = _chirp_sums(b, dw * h, m, float(w[0]) * h)
        table = np.real(X * np.exp(1j * float(w[0]) * x0))
        bound = h**4 / 384.0 * float(np.sum(a * w**4))
        return TabulatedProfile(x0, h, table, shortest_wavelength=float(self.band[0]),
                                error_bound=bound, label=self.spectrum.name, seed=self.seed)


    def covering(self, x0: float, x1: float):
        """A table (:meth:`tabulate`, default spacing) covering at least ``[x0, x1]``; the last one
        built is kept and reused by every run whose path it covers (the speeds of a Monte-Carlo
        study share one table per seed), and rebuilt a quarter wider when a path leaves it.  The
        nodes always lie on the grid ``i h``, so a position reads the same nodes from any table
        (results do not depend on which runs came first, to round-off)."""
        t = self._tables.get("last")
        if t is None or x0 < t.x0 or x1 > t.x1:
            if t is not None:
                x0, x1 = min(x0, t.x0), max(x1, t.x1)
            pad = 0.125 * (x1 - x0)
            t = self._tables["last"] = self.tabulate(x0 - pad, x1 + pad)
        return t


#: Nodes per shortest wavelength of :meth:`RandomProfile.tabulate`.
NODES_PER_WAVELENGTH = 32
_NODE_BLOCK = 256


@lru_cache(maxsize=64)
def _chirp_filter(alpha: float, n: int, m: int, shift: float):
    """Bluestein's chirps for ``n`` inputs and ``m`` outputs (cached: a study has few of them):
    the input chirp, the FFT of the filter and the output chirp times ``exp(i shift j)``."""
    from scipy import fft

    size = fft.next_fast_len(n + m - 1)
    idx = np.arange(size)
    lag = np.where(idx < m, idx, idx - size).astype(np.float64)  # lags -(n-1)..(m-1)
    chirp = np.exp(-0.5j * alpha * lag * lag)
    chirp[m:size - n + 1] = 0.0
    k = np.arange(n, dtype=np.float64)
    j = np.arange(m, dtype=np.float64)
    pre = np.exp(0.5j * alpha * k * k)[:, None]
    post = np.exp(1j * (0.5 * alpha * j * j + shift * j))[:, None]
    return size, pre, fft.fft(chirp)[:, None], post


def _chirp_sums(b, alpha: float, m: int, shift: float = 0.0):
    """``X[j, d] = exp(i shift j) sum_k b[k, d] exp(i alpha j k)`` for ``j < m`` (Bluestein's
    algorithm: a convolution with a chirp, by FFTs of length about ``n + m``)."""
    from scipy import fft

    n = b.shape[0]
    size, pre, W, post = _chirp_filter(float(alpha), n, m, float(shift))
    u = np.zeros((size, b.shape[1]), dtype=complex)
    u[:n] = b * pre
    y = fft.ifft(fft.fft(u, axis=0) * W, axis=0)[:m]
    return y * post
