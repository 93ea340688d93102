"""Compiled time-stepping kernel for the coupled vehicle–bridge equations (Eq. 50).

The system ``M(t) q'' + C(t) q' + K(t) q = F(t)`` with ``q = [qv, A]`` has an arrowhead
structure: each car's two DOFs couple only with the beam modes, and the time-dependent parts
come only from the axles that are on the span.  Each step therefore

1. evaluates the mode shapes at the axles on the span (sine/cosine recurrences),
2. forms the effective matrix ``K + c_M M + c_C C`` directly in that structure,
3. eliminates every car's 2x2 block (static condensation), and
4. solves the remaining ``n x n`` modal system by Gaussian elimination with partial pivoting.

This is algebraically the same computation as :mod:`vbi_study.reference` (full matrices,
``numpy.linalg.solve``); the tests hold the two to 1e-9.  No allocation happens inside the
step loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

WILSON, NEWMARK = 0, 1


@njit(cache=True)
def _shapes(x, kw, phi, dphi):
    """phi_j = sin(k_j x), dphi_j = k_j cos(k_j x) for k_j = j k_1 by angle addition."""
    th = kw[0] * x
    s1 = np.sin(th)
    c1 = np.cos(th)
    s = s1
    c = c1
    for j in range(kw.shape[0]):
        phi[j] = s
        dphi[j] = kw[j] * c
        s, c = s * c1 + c * s1, c * c1 - s * s1


@njit(cache=True)
def _positions(t, v0, acc, offs, L, kw, act, phi, dphi):
    s = v0 * t + 0.5 * acc * t * t
    for a in range(offs.shape[0]):
        x = s - offs[a]
        if 0.0 <= x <= L:
            act[a] = True
            _shapes(x, kw, phi[a], dphi[a])
        else:
            act[a] = False
            phi[a, :] = 0.0
            dphi[a, :] = 0.0
    return v0 + acc * t


@njit(cache=True)
def _solve_dense(E, b):
    """Solve E x = b in place (b becomes x) by Gaussian elimination with partial pivoting."""
    n = b.shape[0]
    for k in range(n):
        p = k
        big = abs(E[k, k])
        for i in range(k + 1, n):
            if abs(E[i, k]) > big:
                big = abs(E[i, k])
                p = i
        if p != k:
            for j in range(k, n):
                E[k, j], E[p, j] = E[p, j], E[k, j]
            b[k], b[p] = b[p], b[k]
        piv = E[k, k]
        for i in range(k + 1, n):
            f = E[i, k] / piv
            if f != 0.0:
                for j in range(k + 1, n):
                    E[i, j] -= f * E[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= E[k, j] * b[j]
        b[k] = s / E[k, k]


@njit(cache=True)
def _rhs(out, p, q, v, acc, act, phi, dphi, r, r1, r2, P, Mw, Cs, Ks, pptr, pidx,
         adof, KG2, CG2, Mb, Cb, Mv2, Cv2, cdof, wp, wq, wq1):
    """out = F(t) + M(t) p + C(t) q."""
    n = Mb.shape[0]
    nd = out.shape[0] - n
    na = P.shape[0]
    out[:] = 0.0
    for c in range(cdof.shape[0]):
        d = cdof[c]
        for i in range(2):
            for j in range(2):
                out[d + i] += Mv2[c, i, j] * p[d + j] + Cv2[c, i, j] * q[d + j]
    for j in range(n):
        out[nd + j] = Mb[j] * p[nd + j] + Cb[j] * q[nd + j]
    for a in range(na):
        d = adof[a]
        if d >= 0:
            out[d] += KG2[a, 0] * r[a] + v * CG2[a, 0] * r1[a]
            out[d + 1] += KG2[a, 1] * r[a] + v * CG2[a, 1] * r1[a]
        if act[a]:
            sp = 0.0
            sq = 0.0
            sq1 = 0.0
            for j in range(n):
                sp += phi[a, j] * p[nd + j]
                sq += phi[a, j] * q[nd + j]
                sq1 += dphi[a, j] * q[nd + j]
            wp[a] = sp
            wq[a] = sq
            wq1[a] = sq1
    for a in range(na):
        if not act[a]:
            continue
        d = adof[a]
        s = P[a]
        for k in range(pptr[a], pptr[a + 1]):
            b = pidx[k]
            s -= Ks[a, b] * r[b] + v * Cs[a, b] * r1[b] + Mw[a, b] * (v * v * r2[b] + acc * r1[b])
            if act[b]:
                s += Mw[a, b] * wp[b] + Cs[a, b] * wq[b] + 2.0 * v * Mw[a, b] * wq1[b]
        if d >= 0:
            out[d] -= CG2[a, 0] * wq[a]
            out[d + 1] -= CG2[a, 1] * wq[a]
            s -= CG2[a, 0] * q[d] + CG2[a, 1] * q[d + 1]
        for j in range(n):
            out[nd + j] += s * phi[a, j]


@njit(cache=True)
def _effective_solve(x, R, cm, cc, ck, v, acc, kw, act, phi, dphi, Mw, Cs, Ks, pptr, pidx,
                     adof, KG2, CG2, Mb, Cb, Kb, Mv2, Cv2, Kv2, cdof, acar,
                     E, Bv, Bm, U, Rm):
    """Solve (ck K + cm M + cc C) x = R at the current axle positions."""
    n = Mb.shape[0]
    nd = R.shape[0] - n
    na = adof.shape[0]
    E[:, :] = 0.0
    for j in range(n):
        E[j, j] = ck * Kb[j] + cm * Mb[j] + cc * Cb[j]
    ncar = cdof.shape[0]
    for c in range(ncar):
        acar[c] = False
    for a in range(na):
        if not act[a]:
            continue
        U[:] = 0.0
        for k in range(pptr[a], pptr[a + 1]):
            b = pidx[k]
            if not act[b]:
                continue
            m = Mw[a, b]
            c0 = cm * m + cc * Cs[a, b] + ck * Ks[a, b]
            c1 = 2.0 * cc * v * m + ck * (v * Cs[a, b] + acc * m)
            c2 = ck * v * v * m
            for j in range(n):
                U[j] += (c0 - c2 * kw[j] * kw[j]) * phi[b, j] + c1 * dphi[b, j]
        for i in range(n):
            pa = phi[a, i]
            if pa != 0.0:
                for j in range(n):
                    E[i, j] += pa * U[j]
        d = adof[a]
        if d >= 0:
            c = d // 2  # car DOFs are stored pairwise from 0
            if not acar[c]:
                acar[c] = True
                Bv[d, :] = 0.0
                Bv[d + 1, :] = 0.0
                Bm[:, d] = 0.0
                Bm[:, d + 1] = 0.0
            for i in range(2):
                g = ck * KG2[a, i] + cc * CG2[a, i]
                h = ck * v * CG2[a, i]
                for j in range(n):
                    Bv[d + i, j] -= g * phi[a, j] + h * dphi[a, j]
                    Bm[j, d + i] -= phi[a, j] * g
    for j in range(n):
        Rm[j] = R[nd + j]
    # static condensation of each car's 2x2 block
    for c in range(ncar):
        d = cdof[c]
        d00 = ck * Kv2[c, 0, 0] + cm * Mv2[c, 0, 0] + cc * Cv2[c, 0, 0]
        d01 = ck * Kv2[c, 0, 1] + cm * Mv2[c, 0, 1] + cc * Cv2[c, 0, 1]
        d10 = ck * Kv2[c, 1, 0] + cm * Mv2[c, 1, 0] + cc * Cv2[c, 1, 0]
        d11 = ck * Kv2[c, 1, 1] + cm * Mv2[c, 1, 1] + cc * Cv2[c, 1, 1]
        det = d00 * d11 - d01 * d10
        i00 = d11 / det
        i01 = -d01 / det
        i10 = -d10 / det
        i11 = d00 / det
        if acar[c]:
            r0 = R[d]
            r1 = R[d + 1]
            # G = Di @ Bv (2 x n), stored back in Bv rows
            for j in range(n):
                b0 = Bv[d, j]
                b1 = Bv[d + 1, j]
                Bv[d, j] = i00 * b0 + i01 * b1
                Bv[d + 1, j] = i10 * b0 + i11 * b1
            y0 = i00 * r0 + i01 * r1
            y1 = i10 * r0 + i11 * r1
            for i in range(n):
                m0 = Bm[i, d]
                m1 = Bm[i, d + 1]
                if m0 != 0.0 or m1 != 0.0:
                    Rm[i] -= m0 * y0 + m1 * y1
                    for j in range(n):
                        E[i, j] -= m0 * Bv[d, j] + m1 * Bv[d + 1, j]
    _solve_dense(E, Rm)
    for j in range(n):
        x[nd + j] = Rm[j]
    for c in range(ncar):
        d = cdof[c]
        if acar[c]:
            # x_v = Di (R_v - Bv x_m) = y - (Di Bv) x_m
            d00 = ck * Kv2[c, 0, 0] + cm * Mv2[c, 0, 0] + cc * Cv2[c, 0, 0]
            d01 = ck * Kv2[c, 0, 1] + cm * Mv2[c, 0, 1] + cc * Cv2[c, 0, 1]
            d10 = ck * Kv2[c, 1, 0] + cm * Mv2[c, 1, 0] + cc * Cv2[c, 1, 0]
            d11 = ck * Kv2[c, 1, 1] + cm * Mv2[c, 1, 1] + cc * Cv2[c, 1, 1]
            det = d00 * d11 - d01 * d10
            y0 = (d11 * R[d] - d01 * R[d + 1]) / det
            y1 = (-d10 * R[d] + d00 * R[d + 1]) / det
            for j in range(n):
                y0 -= Bv[d, j] * Rm[j]
                y1 -= Bv[d + 1, j] * Rm[j]
            x[d] = y0
            x[d + 1] = y1
        else:
            d00 = ck * Kv2[c, 0, 0] + cm * Mv2[c, 0, 0] + cc * Cv2[c, 0, 0]
            d01 = ck * Kv2[c, 0, 1] + cm * Mv2[c, 0, 1] + cc * Cv2[c, 0, 1]
            d10 = ck * Kv2[c, 1, 0] + cm * Mv2[c, 1, 0] + cc * Cv2[c, 1, 0]
            d11 = ck * Kv2[c, 1, 1] + cm * Mv2[c, 1, 1] + cc * Cv2[c, 1, 1]
            det = d00 * d11 - d01 * d10
            x[d] = (d11 * R[d] - d01 * R[d + 1]) / det
            x[d + 1] = (-d10 * R[d] + d00 * R[d + 1]) / det


@njit(cache=True)
def _contact(Qrow, u, ud, udd, v, acc, kw, act, phi, dphi, r, r1, r2, P, Mw, Cs, Ks,
             pptr, pidx, adof, KG2, CG2, w, wd, wdd):
    """Wheel-rail contact forces (downward on the rail) at every axle, static load included."""
    n = kw.shape[0]
    na = P.shape[0]
    nd = u.shape[0] - n
    for b in range(na):
        s0 = r[b]
        s1 = v * r1[b]
        s2 = v * v * r2[b] + acc * r1[b]
        if act[b]:
            for j in range(n):
                A = u[nd + j]
                Ad = ud[nd + j]
                s0 += phi[b, j] * A
                s1 += phi[b, j] * Ad + v * dphi[b, j] * A
                s2 += phi[b, j] * udd[nd + j] + 2.0 * v * dphi[b, j] * Ad \
                    + (acc * dphi[b, j] - v * v * kw[j] * kw[j] * phi[b, j]) * A
        w[b] = s0
        wd[b] = s1
        wdd[b] = s2
    for a in range(na):
        s = P[a]
        for k in range(pptr[a], pptr[a + 1]):
            b = pidx[k]
            s -= Mw[a, b] * wdd[b] + Ks[a, b] * w[b] + Cs[a, b] * wd[b]
        d = adof[a]
        if d >= 0:
            s += KG2[a, 0] * u[d] + KG2[a, 1] * u[d + 1] + CG2[a, 0] * ud[d] + CG2[a, 1] * ud[d + 1]
        Qrow[a] = s


@njit(cache=True)
def integrate(method, p1, p2, dt, nsteps, v0, acc, L, kw, Mb, Cb, Kb, offs, P, Mw, Cs, Ks,
              pptr, pidx, adof, KG2, CG2, Mv2, Cv2, Kv2, cdof, rr_e, rr_o, has_r,
              U, V, Acc, Q):
    """March ``nsteps`` steps of Wilson-theta (method 0, p1 = theta) or Newmark (method 1,
    p1 = beta, p2 = gamma) from rest; fill U, V, Acc (nsteps+1, N) and Q (nsteps+1, na)."""
    n = kw.shape[0]
    N = U.shape[1]
    na = offs.shape[0]
    ncar = cdof.shape[0]
    nd = N - n
    phi = np.zeros((na, n))
    dphi = np.zeros((na, n))
    act = np.zeros(na, dtype=np.bool_)
    acar = np.zeros(max(ncar, 1), dtype=np.bool_)
    E = np.zeros((n, n))
    Bv = np.zeros((max(nd, 1), n))
    Bm = np.zeros((n, max(nd, 1)))
    Uw = np.zeros(n)
    Rm = np.zeros(n)
    R = np.zeros(N)
    x = np.zeros(N)
    p = np.zeros(N)
    q = np.zeros(N)
    wp = np.zeros(na)
    wq = np.zeros(na)
    wq1 = np.zeros(na)
    w0 = np.zeros(na)
    w1 = np.zeros(na)
    w2 = np.zeros(na)

    if method == WILSON:
        th = p1
        tau = th * dt
        a0 = 6.0 / (tau * tau)
        a1 = 3.0 / tau
        a2 = 2.0 * a1
        a3 = 0.5 * tau
        cp2, cp3 = a2, 2.0
        cq2, cq3 = 2.0, a3
    else:
        beta, gamma = p1, p2
        tau = dt
        a0 = 1.0 / (beta * dt * dt)
        a1 = gamma / (beta * dt)
        a2 = 1.0 / (beta * dt)
        a3 = 0.5 / beta - 1.0
        cp2, cp3 = a2, a3
        cq2, cq3 = gamma / beta - 1.0, 0.5 * dt * (gamma / beta - 2.0)

    # initial state: rest, static equilibrium; acceleration from M(0) a = F(0)
    v = _positions(0.0, v0, acc, offs, L, kw, act, phi, dphi)
    ro = 0
    _rhs(R, p, q, v, acc, act, phi, dphi, rr_o[ro, 0], rr_o[ro, 1], rr_o[ro, 2], P, Mw, Cs, Ks,
         pptr, pidx, adof, KG2, CG2, Mb, Cb, Mv2, Cv2, cdof, wp, wq, wq1)
    _effective_solve(x, R, 1.0, 0.0, 0.0, v, acc, kw, act, phi, dphi, Mw, Cs, Ks, pptr, pidx,
                     adof, KG2, CG2, Mb, Cb, Kb, Mv2, Cv2, Kv2, cdof, acar, E, Bv, Bm, Uw, Rm)
    for i in range(N):
        U[0, i] = 0.0
        V[0, i] = 0.0
        Acc[0, i] = x[i]
    _contact(Q[0], U[0], V[0], Acc[0], v, acc, kw, act, phi, dphi, rr_o[ro, 0], rr_o[ro, 1],
             rr_o[ro, 2], P, Mw, Cs, Ks, pptr, pidx, adof, KG2, CG2, w0, w1, w2)

    for k in range(nsteps):
        t = k * dt
        te = t + tau
        ve = _positions(te, v0, acc, offs, L, kw, act, phi, dphi)
        re = k if has_r else 0
        for i in range(N):
            p[i] = a0 * U[k, i] + cp2 * V[k, i] + cp3 * Acc[k, i]
            q[i] = a1 * U[k, i] + cq2 * V[k, i] + cq3 * Acc[k, i]
        _rhs(R, p, q, ve, acc, act, phi, dphi, rr_e[re, 0], rr_e[re, 1], rr_e[re, 2], P, Mw,
             Cs, Ks, pptr, pidx, adof, KG2, CG2, Mb, Cb, Mv2, Cv2, cdof, wp, wq, wq1)
        _effective_solve(x, R, a0, a1, 1.0, ve, acc, kw, act, phi, dphi, Mw, Cs, Ks, pptr,
                         pidx, adof, KG2, CG2, Mb, Cb, Kb, Mv2, Cv2, Kv2, cdof, acar, E, Bv,
                         Bm, Uw, Rm)
        if method == WILSON:
            for i in range(N):
                an = (6.0 / (th * tau * tau)) * (x[i] - U[k, i]) - (6.0 / (th * tau)) * V[k, i] \
                    + (1.0 - 3.0 / th) * Acc[k, i]
                Acc[k + 1, i] = an
                V[k + 1, i] = V[k, i] + 0.5 * dt * (an + Acc[k, i])
                U[k + 1, i] = U[k, i] + dt * V[k, i] + dt * dt / 6.0 * (an + 2.0 * Acc[k, i])
            vo = _positions(t + dt, v0, acc, offs, L, kw, act, phi, dphi)
        else:
            for i in range(N):
                an = a0 * (x[i] - U[k, i]) - a2 * V[k, i] - a3 * Acc[k, i]
                U[k + 1, i] = x[i]
                Acc[k + 1, i] = an
                V[k + 1, i] = V[k, i] + dt * ((1.0 - gamma) * Acc[k, i] + gamma * an)
            vo = ve
        ro = k + 1 if has_r else 0
        _contact(Q[k + 1], U[k + 1], V[k + 1], Acc[k + 1], vo, acc, kw, act, phi, dphi,
                 rr_o[ro, 0], rr_o[ro, 1], rr_o[ro, 2], P, Mw, Cs, Ks, pptr, pidx, adof, KG2,
                 CG2, w0, w1, w2)
