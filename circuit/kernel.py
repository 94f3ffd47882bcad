"""The per-step kernel of the component-level solver (numba, cache=True).

One trapezoidal step of the MNA system  A x = S z + B f(E x)  with a constant step h:
A (resistors, sources, capacitor companion conductances 2C/h) is prefactored once per
h, so x = Xz z + Xf f and only the controlling voltages c = E x are unknown:

    c = Cz z + Cf f(c)        (n_c ~ 14 unknowns, Newton with the exact Jacobian)

where z = [2C/h v_n + i_n (companion history of each capacitor); u; 1]. After
Newton, the capacitor voltages and the two board outputs are the rows Dz z + Df f.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from circuit.elements import LAW_PRODUCT_TANH, LAW_SAT, LAW_TANH_GM

NEWTON_TOL_V = 1e-10  # stop once a Newton correction is below this (quadratic: next ~1e-20)
# A first correction below this is accepted at once: Newton's error after it is
# ~ (curvature) x (correction)^2 <= 0.1 /V x (1e-6 V)^2 = 1e-13 V (the product term has
# curvature k = 0.1 /V; tanh stages run at |arg| << 1, the clamps are linear inside).
NEWTON_ACCEPT_FIRST_V = 1e-6
NEWTON_MAX_IT = 30


@njit(cache=True)
def eval_laws(ftype, fpar, fctrl, c, f, d):
    """f[k] = law_k(c) and d[k, m] = d law_k / d c[fctrl[k, m]]."""
    for k in range(ftype.shape[0]):
        t = ftype[k]
        if t == LAW_TANH_GM:
            isat, gm, off = fpar[k, 0], fpar[k, 1], fpar[k, 2]
            th = math.tanh(gm * (c[fctrl[k, 0]] + off) / isat)
            f[k] = isat * th
            d[k, 0] = gm * (1.0 - th * th)
        elif t == LAW_PRODUCT_TANH:
            isat, gm, kk, off = fpar[k, 0], fpar[k, 1], fpar[k, 2], fpar[k, 3]
            c0, c1, c2 = c[fctrl[k, 0]], c[fctrl[k, 1]], c[fctrl[k, 2]]
            th = math.tanh(gm * (kk * c0 * c1 + c2 + off) / isat)
            f[k] = isat * th
            g = gm * (1.0 - th * th)
            d[k, 0] = g * kk * c1
            d[k, 1] = g * kk * c0
            d[k, 2] = g
        elif t == LAW_SAT:
            lo, hi, knee = fpar[k, 0], fpar[k, 1], fpar[k, 2]
            x = c[fctrl[k, 0]]
            if x > hi - knee:
                th = math.tanh((x - hi + knee) / knee)
                f[k] = hi - knee + knee * th
                d[k, 0] = 1.0 - th * th
            elif x < lo + knee:
                th = math.tanh((x - lo - knee) / knee)
                f[k] = lo + knee + knee * th
                d[k, 0] = 1.0 - th * th
            else:
                f[k] = x
                d[k, 0] = 1.0


@njit(cache=True)
def _solve_inplace(J, r):
    """Gaussian elimination with partial pivoting: r <- J^-1 r (J is overwritten)."""
    n = r.shape[0]
    for i in range(n):
        p = i
        big = abs(J[i, i])
        for j in range(i + 1, n):
            if abs(J[j, i]) > big:
                big = abs(J[j, i])
                p = j
        if big == 0.0:
            return False
        if p != i:
            for k in range(n):
                tmp = J[i, k]
                J[i, k] = J[p, k]
                J[p, k] = tmp
            tmp = r[i]
            r[i] = r[p]
            r[p] = tmp
        inv = 1.0 / J[i, i]
        for j in range(i + 1, n):
            m = J[j, i] * inv
            if m != 0.0:
                for k in range(i + 1, n):
                    J[j, k] -= m * J[i, k]
                r[j] -= m * r[i]
    for i in range(n - 1, -1, -1):
        s = r[i]
        for k in range(i + 1, n):
            s -= J[i, k] * r[k]
        r[i] = s / J[i, i]
    return True


@njit(cache=True)
def newton_controls(Cf, ftype, fpar, fctrl, c0, c, f, d, J, r):
    """Solve c = c0 + Cf f(c) in place (c holds the initial guess); returns iterations or -1."""
    nc = c.shape[0]
    nf = ftype.shape[0]
    for it in range(NEWTON_MAX_IT):
        eval_laws(ftype, fpar, fctrl, c, f, d)
        for i in range(nc):
            s = c0[i] - c[i]
            for k in range(nf):
                s += Cf[i, k] * f[k]
            r[i] = s
            for j in range(nc):
                J[i, j] = 0.0
            J[i, i] = 1.0
        for k in range(nf):
            nctl = 3 if ftype[k] == LAW_PRODUCT_TANH else 1
            for m in range(nctl):
                j = fctrl[k, m]
                dk = d[k, m]
                for i in range(nc):
                    J[i, j] -= Cf[i, k] * dk
        if not _solve_inplace(J, r):
            return -1
        big = 0.0
        for i in range(nc):
            c[i] += r[i]
            if abs(r[i]) > big:
                big = abs(r[i])
        if not math.isfinite(big):
            return -1
        if big < NEWTON_TOL_V or (it == 0 and big < NEWTON_ACCEPT_FIRST_V):
            eval_laws(ftype, fpar, fctrl, c, f, d)
            return it + 1
    return -1


@njit(cache=True)
def trap_step(P, dims, fint, fpar, st, u, h, work):
    """One trapezoidal step of length h (P packs the matrices of h), DAC held at u.

    dims = [n_cap, n_c, n_f, n_z, n_rows(D)]; P rows: [Cz | Cf] (n_c), [Dz | Df] (n_d),
    2C/h, su. fint = [law kind | 3 control indices] per nonlinear element.
    st = [v_cap | i_cap | c | c_prev | u_prev, x1, x2, h_prev].
    Returns Newton iterations, or -1 (st unchanged) if Newton failed.
    """
    ncap, nc, nf, nz, nd = dims[0], dims[1], dims[2], dims[3], dims[4]
    Cz = P[0:nc, 0:nz]
    Cf = P[0:nc, nz:nz + nf]
    Dz = P[nc:nc + nd, 0:nz]
    Df = P[nc:nc + nd, nz:nz + nf]
    geq = P[nc + nd, 0:ncap]
    su = P[nc + nd + 1, 0:ncap]
    ftype = fint[:, 0]
    fctrl = fint[:, 1:4]
    J = work[work.shape[0] - nc * nc:].reshape((nc, nc))
    o_i, o_c, o_cp = ncap, 2 * ncap, 2 * ncap + nc
    o_tail = 2 * ncap + 2 * nc
    # work = [z (nz) | c0 (nc) | c (nc) | f (nf) | d (3 nf) | r (nc) | out (ncap + 2)]
    z = work[0:nz]
    c0 = work[nz:nz + nc]
    c = work[nz + nc:nz + 2 * nc]
    f = work[nz + 2 * nc:nz + 2 * nc + nf]
    d = work[nz + 2 * nc + nf:nz + 2 * nc + 4 * nf].reshape((nf, 3))
    r = work[nz + 2 * nc + 4 * nf:nz + 3 * nc + 4 * nf]
    # A jump of the held DAC value moves the capacitor currents at once (at fixed
    # capacitor voltages): the companion history must start from the new currents.
    du = u - st[o_tail]
    for j in range(ncap):
        z[j] = geq[j] * st[j] + st[o_i + j] + su[j] * du
    z[ncap] = u
    z[ncap + 1] = 1.0
    for i in range(nc):
        s = 0.0
        for j in range(nz):
            s += Cz[i, j] * z[j]
        c0[i] = s
        # predictor: linear extrapolation when the previous step had the same length
        if st[o_tail + 3] == h:
            c[i] = 2.0 * st[o_c + i] - st[o_cp + i]
        else:
            c[i] = st[o_c + i]
    it = newton_controls(Cf, ftype, fpar, fctrl, c0, c, f, d, J, r)
    if it < 0:
        return -1
    for i in range(nd):
        s = 0.0
        for j in range(nz):
            s += Dz[i, j] * z[j]
        for k in range(nf):
            s += Df[i, k] * f[k]
        if i < ncap:
            vnew = s
            # i_{n+1} = 2C/h (v_{n+1} - v_n) - i_n^+  (i_n^+ after the DAC jump)
            st[o_i + i] = geq[i] * (vnew - st[i]) - (st[o_i + i] + su[i] * du)
            st[i] = vnew
        else:
            st[o_tail + 1 + (i - ncap)] = s
    for i in range(nc):
        st[o_cp + i] = st[o_c + i]
        st[o_c + i] = c[i]
    st[o_tail] = u
    st[o_tail + 3] = h
    return it


def work_size(nz: int, nc: int, nf: int) -> int:
    return nz + 3 * nc + 4 * nf + nc * nc


def empty_state(ncap: int, nc: int) -> np.ndarray:
    return np.zeros(2 * ncap + 2 * nc + 4)
