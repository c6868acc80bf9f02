"""The memories of the Caputo stepper as flat arrays, and their one compiled step.

A memory owns the past values f_j of a Caputo equation and returns y0 + S_n (the lag sum of
:mod:`slfm_mujoco.fractional.caputo`) when f_n is pushed. Three kinds share one layout, so
that a compiled loop can hold any of them and step it by :func:`push`:

=========  =====================================  ==========================================
kind       ``state`` rows (n columns: the states)  ``weights``
=========  =====================================  ==========================================
RUNNING    0: y0 + the closed intervals, 1: f_n   (1, 1): c0 = h/2 (q = 1)
SOE        y0, w_k H_k (n_modes), the windows of  (2 cap, 1 + n_modes + 2 cap): the lag-sum
           left and right values (cap each)       rows of the PECE and the explicit step
FULL       y0, the left values f_0..f_cap, the    (3, cap + 1): c0 L̃ and c0 R̃, descending,
           right values (row 0 of them unused)    and c0 (row 2, column 0)
=========  =====================================  ==========================================

``dims`` = (kind, cap, block, n_exact, n_modes, counter): the counter is the filled window
length (SOE), the number of pushed values (FULL) or 1 once f_n is held (RUNNING); it is
the memory's only integer state. ``fold`` (n_modes, 2 block + 1) holds, for SOE, the
matrix that folds ``block`` intervals into the modes and, as its last column, the modes'
decay over those intervals. Sums run in the order of their index for every column, so a
state stepped beside others rounds as it does alone.
"""

from __future__ import annotations

import numpy as np

from slfm_mujoco.jit import njit

RUNNING, SOE, FULL = 0, 1, 2
KIND, CAP, BLOCK, EXACT, MODES, COUNTER = range(6)


@njit
def _row_dot(weights, w0: int, rows, r0: int, count: int, out) -> None:
    """out[j] += Σ_i weights[w0 + i] rows[r0 + i, j], i = 0..count−1, in the order of i.

    The sums are kept where the compiler can vectorize them: in local sums (four columns
    at a time) for fewer than 8 columns, else four rows at a time per load and store of
    ``out``. Each column adds its terms in the order of i either way.
    """
    n = out.size
    if n < 8:
        j = 0
        if n >= 4:
            a0, a1, a2, a3 = out[0], out[1], out[2], out[3]
            for i in range(count):
                w, r = weights[w0 + i], r0 + i
                a0 += w * rows[r, 0]
                a1 += w * rows[r, 1]
                a2 += w * rows[r, 2]
                a3 += w * rows[r, 3]
            out[0], out[1], out[2], out[3] = a0, a1, a2, a3
            j = 4
        for c in range(j, n):
            a = out[c]
            for i in range(count):
                a += weights[w0 + i] * rows[r0 + i, c]
            out[c] = a
        return
    i = 0
    while i + 4 <= count:
        wa, wb, wc, wd = (
            weights[w0 + i],
            weights[w0 + i + 1],
            weights[w0 + i + 2],
            weights[w0 + i + 3],
        )
        ra, rb, rc, rd = rows[r0 + i], rows[r0 + i + 1], rows[r0 + i + 2], rows[r0 + i + 3]
        for j in range(n):
            a = out[j]
            a += wa * ra[j]
            a += wb * rb[j]
            a += wc * rc[j]
            a += wd * rd[j]
            out[j] = a
        i += 4
    for last in range(i, count):
        w, ra = weights[w0 + last], rows[r0 + last]
        for j in range(n):
            out[j] += w * ra[j]


@njit
def _fold(fold, nb: int, nm: int, state, o_f: int, o_r: int) -> None:
    """Fold the window's oldest nb intervals into the modes (rows 1..nm).

    Mode k += Σ_i fold[k, i] f_i + Σ_i fold[k, nb + i] r_i, f the left values (rows o_f..),
    r the right values (rows o_r..), the sum from 0 in the order of i.
    """
    n = state.shape[1]
    acc = np.empty(n)
    for k in range(nm):
        weights = fold[k]
        acc[:] = 0.0
        _row_dot(weights, 0, state, o_f, nb, acc)
        _row_dot(weights, nb, state, o_r, nb, acc)
        for j in range(n):
            state[1 + k, j] += acc[j]


@njit
def push(dims, weights, fold, state, f_left, f_right, explicit: bool, out) -> None:
    """Store f_n (``f_left``) and the right value of [t_(n−1), t_n]; out = y0 + S_n.

    ``explicit`` adds the rectangle c0 f_n of the last interval (the explicit step); the
    PECE step adds its own corrector. Arrays as in the module docstring; out (n,).
    """
    kind, n = dims[KIND], out.size
    if kind == RUNNING:
        c0 = weights[0, 0]
        if dims[COUNTER]:
            for j in range(n):
                state[0, j] = state[0, j] + c0 * (state[1, j] + f_right[j])
        dims[COUNTER] = 1
        for j in range(n):
            state[1, j] = f_left[j]
            out[j] = state[0, j] + c0 * f_left[j]
            if explicit:
                out[j] = out[j] + c0 * f_left[j]
        return
    cap = dims[CAP]
    if kind == FULL:
        m = dims[COUNTER]
        for j in range(n):
            state[1 + m, j] = f_left[j]
            state[2 + cap + m, j] = f_right[j]
        dims[COUNTER] = m + 1
        for j in range(n):
            out[j] = 0.0
        _row_dot(weights[0], cap - m, state, 1, m + 1, out)
        for j in range(n):
            out[j] = out[j] + state[0, j]
        if m:
            tail = out.copy()
            for j in range(n):
                tail[j] = 0.0
            _row_dot(weights[1], cap - m, state, 3 + cap, m, tail)
            for j in range(n):
                out[j] = out[j] + tail[j]
        if explicit:
            c0 = weights[2, 0]
            for j in range(n):
                out[j] = out[j] + c0 * f_left[j]
        return
    # SOE: rows 0 (y0), 1..nm (modes), the left window, then the right window
    nm, nb, ne = dims[MODES], dims[BLOCK], dims[EXACT]
    o_f, o_r = 1 + nm, 1 + nm + cap
    r = dims[COUNTER] + 1
    for j in range(n):
        state[o_f + r - 1, j] = f_left[j]
        state[o_r + r - 1, j] = f_right[j]
    for j in range(n):
        out[j] = 0.0
    # the row's weights vanish outside y0, the modes, the window's first r left values and
    # its right values 1..r−1: those columns are skipped (adding 0·x changes no sum)
    row = weights[(cap if explicit else 0) + r - 1]
    _row_dot(row, 0, state, 0, 1 + nm + r, out)
    _row_dot(row, o_r + 1, state, o_r + 1, r - 1, out)
    if r == cap:
        for k in range(nm):
            decay = fold[k, 2 * nb]
            for j in range(n):
                state[1 + k, j] *= decay
        _fold(fold, nb, nm, state, o_f, o_r + 1)
        for i in range(ne):
            for j in range(n):
                state[o_f + i, j] = state[o_f + nb + i, j]
                state[o_r + i, j] = state[o_r + nb + i, j]
        r = ne
    dims[COUNTER] = r
