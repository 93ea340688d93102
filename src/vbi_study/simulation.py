"""``simulate``: run one vehicle (or train) across the bridge and return a :class:`Response`.

Time integration
----------------
Both integrators march the coupled equations (Eq. 50) from rest in static equilibrium
(``q = q' = 0``; ``q''(0)`` from ``M(0) q'' = F(0)``).  The first (leading) axle is at the left
support at ``t = 0``; the crossing window ends when the last axle leaves the right support,
optionally followed by a free-vibration ``tail``.

* **Wilson-theta** (Bathe & Wilson 1976): the equilibrium is enforced at ``t + theta dt``.  The
  time-dependent ``M, C, K`` *and* the load ``F`` are evaluated exactly at ``t + theta dt``
  (axle positions, speed and irregularity at that instant), not extrapolated.
* **Newmark-beta** (average acceleration by default, beta = 1/4, gamma = 1/2): ``M, C, K`` and ``F``
  are evaluated at ``t + dt``.

Outputs (displacements, velocities, accelerations and contact forces) are reported at the
step times ``t_k = k dt``; the contact forces use the mode shapes and irregularity at ``t_k``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import _kernel
from ._validate import finite, integer_at_least, non_negative, positive
from .bridge import Bridge
from .irregularity import CosineDip, Smooth
from .response import Response
from .vehicles import GRAVITY, vehicle_matrices

METHODS = ("wilson-theta", "newmark")


class ResolutionWarning(UserWarning):
    """The time step does not resolve the highest mode or the shortest irregularity wavelength."""


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings.

    Parameters
    ----------
    method : {"wilson-theta", "newmark"}
    dt : float
        Time step [s].
    modes : int
        Number of beam modes ``n`` (Eq. 5).
    theta : float
        Wilson parameter (>= 1; unconditionally stable from about 1.37; paper: 1.4).
    beta, gamma : float
        Newmark parameters (average acceleration: 1/4, 1/2).
    tail : float
        Free-vibration time after the last axle leaves the span [s].
    """

    method: str = "wilson-theta"
    dt: float = 0.005
    modes: int = 1
    theta: float = 1.4
    beta: float = 0.25
    gamma: float = 0.5
    tail: float = 0.0

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"solver.method must be one of {', '.join(METHODS)}, got {self.method!r}")
        positive("solver.dt", self.dt)
        object.__setattr__(self, "modes", integer_at_least("solver.modes", self.modes, 1))
        if finite("solver.theta", self.theta) < 1.0:
            raise ValueError(f"solver.theta must be >= 1, got {self.theta!r}")
        positive("solver.beta", self.beta)
        if finite("solver.gamma", self.gamma) < 0.5:
            raise ValueError(f"solver.gamma must be >= 0.5, got {self.gamma!r}")
        non_negative("solver.tail", self.tail)


def crossing_time(distance: float, speed: float, acceleration: float = 0.0) -> float:
    """Time [s] to travel ``distance`` from speed ``speed`` at constant ``acceleration``."""
    if acceleration == 0.0:
        return distance / speed
    disc = speed * speed + 2.0 * acceleration * distance
    if disc <= 0.0:
        raise ValueError(
            f"acceleration {acceleration!r} m/s^2 stops the vehicle before it crosses "
            f"({distance:.3f} m at {speed!r} m/s)")
    return (math.sqrt(disc) - speed) / acceleration


@lru_cache(maxsize=128)
def _prepared(vehicle, gravity: float):
    vm = vehicle_matrices(vehicle, gravity)
    na = vm.n_axles
    coupled = (vm.Mw != 0) | (vm.Ks != 0) | (vm.Cs != 0)
    pptr = np.zeros(na + 1, dtype=np.int64)
    pidx = []
    for a in range(na):
        nz = np.flatnonzero(coupled[a])
        pidx.extend(nz.tolist())
        pptr[a + 1] = len(pidx)
    ncar = vm.n_dof // 2
    cdof = np.arange(ncar, dtype=np.int64) * 2
    adof = np.full(na, -1, dtype=np.int64)
    KG2 = np.zeros((na, 2))
    CG2 = np.zeros((na, 2))
    for a in range(na):
        # an axle belongs to the car whose two DOFs its suspension couples it to
        cols = np.flatnonzero((vm.KG[a] != 0) | (vm.CG[a] != 0))
        if cols.size:
            d = int(cols.min()) // 2 * 2
            adof[a] = d
            KG2[a] = vm.KG[a, d:d + 2]
            CG2[a] = vm.CG[a, d:d + 2]
    Mv2 = np.array([vm.Mv[d:d + 2, d:d + 2] for d in cdof]).reshape(ncar, 2, 2)
    Cv2 = np.array([vm.Cv[d:d + 2, d:d + 2] for d in cdof]).reshape(ncar, 2, 2)
    Kv2 = np.array([vm.Kv[d:d + 2, d:d + 2] for d in cdof]).reshape(ncar, 2, 2)
    cars = [k for k, d in enumerate(vm.vehicle_first_dof) if d >= 0]
    a1 = int(vm.vehicle_first_axle[cars[0]]) if cars else 0
    arrays = dict(offs=vm.axle_offsets.astype(float), P=vm.P.astype(float), Mw=vm.Mw, Cs=vm.Cs,
                  Ks=vm.Ks, pptr=pptr, pidx=np.array(pidx, dtype=np.int64), adof=adof, KG2=KG2,
                  CG2=CG2, Mv2=Mv2, Cv2=Cv2, Kv2=Kv2, cdof=cdof, a1=a1)
    return vm, arrays


def _check_resolution(bridge, solver, speed, irregularity, stacklevel=3):
    wn = bridge.circular_frequencies(solver.modes)[-1]
    steps_per_period = 2.0 * np.pi / (wn * solver.dt)
    if steps_per_period < 10.0:
        warnings.warn(
            f"solver.dt = {solver.dt:g} s resolves the highest mode ({solver.modes}, "
            f"{wn / 2 / np.pi:.4g} Hz) with {steps_per_period:.3g} steps per period (< 10); "
            "its response is filtered by the integrator", ResolutionWarning, stacklevel=stacklevel)
    lam = getattr(irregularity, "shortest_wavelength", np.inf)
    if np.isfinite(lam):
        steps = lam / (speed * solver.dt)
        if steps < 10.0:
            warnings.warn(
                f"solver.dt = {solver.dt:g} s crosses the shortest irregularity wavelength "
                f"({lam:g} m at {speed:g} m/s) in {steps:.3g} steps (< 10)",
                ResolutionWarning, stacklevel=stacklevel)


def time_grid(vehicle_length: float, bridge: Bridge, speed: float, acceleration: float,
              solver: SolverSettings) -> tuple[float, int]:
    """Crossing time [s] and number of steps of a run."""
    t_cross = crossing_time(bridge.span + vehicle_length, speed, acceleration)
    nsteps = max(1, int(math.ceil((t_cross + solver.tail) / solver.dt - 1e-9)))
    return t_cross, nsteps


def irregularity_samples(irregularity, offsets, speed, acceleration, times) -> np.ndarray:
    """``r, r', r''`` at every axle for each time: shape ``(len(times), 3, n_axles)``."""
    s = speed * times + 0.5 * acceleration * times**2
    x = s[:, None] - offsets[None, :]
    r, r1, r2 = irregularity.evaluate(x)
    return np.ascontiguousarray(np.stack([r, r1, r2], axis=1))


def _method(solver):
    if solver.method == "wilson-theta":
        return _kernel.WILSON, solver.theta, 0.0
    return _kernel.NEWMARK, solver.beta, solver.gamma


def _surface_arrays(irregularity, solver, offsets, speed, acceleration, times):
    """Kernel encoding of a profile: (kind, params, samples at evaluation times, at outputs)."""
    na = len(offsets)
    none = np.zeros((1, 3, na))
    if isinstance(irregularity, Smooth):
        return 0, np.zeros(3), none, none
    if isinstance(irregularity, CosineDip):
        return 1, np.array([irregularity.depth, irregularity.length, irregularity.position]), none, none
    tau = solver.theta * solver.dt if solver.method == "wilson-theta" else solver.dt
    return (2, np.zeros(3), irregularity_samples(irregularity, offsets, speed, acceleration, times[:-1] + tau),
            irregularity_samples(irregularity, offsets, speed, acceleration, times))


def simulate(vehicle, bridge: Bridge, speed: float, *, acceleration: float = 0.0,
             irregularity=None, solver: SolverSettings | None = None,
             gravity: float = GRAVITY, check_resolution: bool = True) -> Response:
    """Run ``vehicle`` across ``bridge`` and return the :class:`~vbi_study.response.Response`.

    Parameters
    ----------
    vehicle : FreightCar, MovingForces or Train
    bridge : Bridge
    speed : float
        Speed ``v`` [m/s] of the leading axle when it reaches the left support (> 0).
    acceleration : float
        Constant longitudinal acceleration ``a`` [m/s^2] (default 0).
    irregularity : Smooth, CosineDip or SampledProfile
        Surface profile ``r(x)`` (default smooth).
    solver : SolverSettings
        Integrator, time step, number of modes, tail.
    gravity : float
        ``g`` [m/s^2] used for the static axle loads (default 9.81).
    check_resolution : bool
        Warn (:class:`ResolutionWarning`) when ``dt`` under-resolves the highest mode or the
        shortest irregularity wavelength.
    """
    if not isinstance(bridge, Bridge):
        raise ValueError(f"bridge must be a Bridge, got {type(bridge).__name__}")
    solver = solver or SolverSettings()
    irregularity = irregularity if irregularity is not None else Smooth()
    speed = positive("speed", speed)
    acceleration = finite("acceleration", acceleration)
    gravity = positive("gravity", gravity)
    vm, arr = _prepared(vehicle, gravity)
    if check_resolution:
        _check_resolution(bridge, solver, speed, irregularity)
    n = solver.modes
    t_cross, nsteps = time_grid(vm.length, bridge, speed, acceleration, solver)
    dt = solver.dt
    kw = bridge.wavenumbers(n)
    Mb, Cb, Kb = bridge.modal_matrices(n)
    na = vm.n_axles
    N = vm.n_dof + n
    times = np.arange(nsteps + 1) * dt
    if acceleration < 0.0:
        # the vehicle must not reverse within the window (a tail on a braking train stops at rest)
        if np.any(speed + acceleration * times < 0.0):
            raise ValueError("acceleration makes the vehicle reverse within the simulated window; "
                             "shorten solver.tail")
    kind, par, rr_e, rr_o = _surface_arrays(irregularity, solver, arr["offs"], speed, acceleration, times)
    U = np.empty((1, nsteps + 1, N))
    V = np.empty((1, nsteps + 1, N))
    A = np.empty((1, nsteps + 1, N))
    Q = np.empty((1, nsteps + 1, na))
    method, p1, p2 = _method(solver)
    peaks = np.empty((1, 10))
    _kernel.integrate(method, p1, p2, dt, nsteps, speed, acceleration, bridge.span, kw, Mb, Cb, Kb,
                      arr["offs"], arr["P"], arr["Mw"], arr["Cs"], arr["Ks"], arr["pptr"],
                      arr["pidx"], arr["adof"], arr["KG2"], arr["CG2"], arr["Mv2"], arr["Cv2"],
                      arr["Kv2"], arr["cdof"], np.array([kind]), par[None, :], rr_e, rr_o, True,
                      U, V, A, Q, t_cross, arr["a1"], bridge.EI, peaks, True)
    U, V, A, Q = U[0], V[0], A[0], Q[0]
    return Response(t=times, q=U, qd=V, qdd=A, contact=Q, bridge=bridge, modes=n,
                    n_vehicle_dof=vm.n_dof, axle_offsets=arr["offs"], speed=speed,
                    acceleration=acceleration, crossing_time=t_cross,
                    vehicle_first_axle=vm.vehicle_first_axle,
                    vehicle_first_dof=vm.vehicle_first_dof,
                    static_loads=arr["P"])
