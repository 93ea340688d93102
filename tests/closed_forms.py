"""Closed-form and independently written reference solutions used by the tests.

Nothing here imports the solver under test: the formulas are written from the textbooks
(Frýba 1999, ch. 1; Clough & Penzien 1993) and from first principles.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp


def beam_frequencies(L, EI, m, modes):
    """omega_j = (j pi / L)^2 sqrt(EI / m) (Timoshenko, simply supported beam)."""
    j = np.arange(1, modes + 1)
    return (j * np.pi / L) ** 2 * np.sqrt(EI / m)


def sdof_sine_response(t, omega, zeta, f0, Omega):
    """x'' + 2 zeta omega x' + omega^2 x = f0 sin(Omega t), x(0) = x'(0) = 0 (exact)."""
    X = f0 / np.hypot(omega**2 - Omega**2, 2 * zeta * omega * Omega)
    psi = np.arctan2(2 * zeta * omega * Omega, omega**2 - Omega**2)
    wd = omega * np.sqrt(1 - zeta**2)
    c1 = X * np.sin(psi)
    c2 = (zeta * omega * c1 - X * Omega * np.cos(psi)) / wd
    return X * np.sin(Omega * t - psi) + np.exp(-zeta * omega * t) * (c1 * np.cos(wd * t) + c2 * np.sin(wd * t))


def fryba_midspan_deflection(t, P, v, L, EI, m, zetas, modes):
    """Midspan deflection under one constant force P crossing at speed v (force on the span).

    Modal equation of mode j: q'' + 2 zeta_j w_j q' + w_j^2 q = (2 P / (m L)) sin(j pi v t / L).
    """
    w = beam_frequencies(L, EI, m, modes)
    y = np.zeros_like(t)
    for j in range(1, modes + 1):
        q = sdof_sine_response(t, w[j - 1], zetas[j - 1], 2 * P / (m * L), j * np.pi * v / L)
        y += q * np.sin(j * np.pi / 2)
    return y


def rayleigh_zetas(L, EI, m, zeta, modes):
    """Modal damping ratios of Rayleigh damping fitted to zeta at the first two frequencies."""
    w = beam_frequencies(L, EI, m, max(modes, 2))
    w1, w2 = w[0], w[1]
    alpha = 2 * zeta * w1 * w2 / (w1 + w2)
    beta = 2 * zeta / (w1 + w2)
    return (alpha / (2 * w) + beta * w / 2)[:modes]


def sprung_mass_on_beam(t_eval, *, mc, k, mu, L, EI, m, v, g=9.81):
    """One-axle sprung mass (mass mc on spring k over an unsprung point mass mu) crossing a
    simply supported beam described by its first mode; written from Newton's laws.

    State: z (sprung-mass displacement from static equilibrium), z', A (modal amplitude), A'.
    The contact point follows the beam: w = phi A, w'' = phi A'' + 2 v phi' A' + v^2 phi'' A.
    Beam: (m L / 2) A'' + K1 A = phi Fc with Fc = (mc + mu) g + k (z - w) - mu w''.
    Returns z, z'', A, A'' at t_eval.
    """
    K1 = 0.5 * L * EI * (np.pi / L) ** 4
    M1 = 0.5 * m * L
    kk = np.pi / L

    def rhs(t, s):
        z, zd, A, Ad = s
        x = v * t
        ph, dph, ddph = np.sin(kk * x), kk * np.cos(kk * x), -kk * kk * np.sin(kk * x)
        w = ph * A
        rest = (mc + mu) * g + k * (z - w) - mu * (2 * v * dph * Ad + v * v * ddph * A)
        Add = (-K1 * A + ph * rest) / (M1 + mu * ph * ph)
        zdd = -k * (z - w) / mc
        return [zd, zdd, Ad, Add]

    sol = solve_ivp(rhs, (0.0, t_eval[-1]), [0.0, 0.0, 0.0, 0.0], method="DOP853",
                    t_eval=t_eval, rtol=1e-12, atol=1e-15)
    z, zd, A, Ad = sol.y
    der = np.array([rhs(t, s) for t, s in zip(sol.t, sol.y.T)])
    return z, der[:, 1], A, der[:, 3]
