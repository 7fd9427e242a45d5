"""Non-negative least squares: argmin_x ||A x - b||_2 subject to x >= 0 (Lawson & Hanson).

The noise fits (:mod:`pipeline.nav.noise`, :mod:`pipeline.nav.noise_terms`) solve problems of
at most 5 unknowns over a few dozen octave taus. Our own active-set loop rather than
``scipy.optimize.nnls``: importing scipy.optimize for it would cost every
``pipeline process`` and ``run`` more time and memory than the solve itself (figures:
benchmarks/README.md). The algorithm is the one scipy implements (Lawson & Hanson, *Solving
Least Squares Problems*, 1995, ch. 23); both return the unique minimiser of a full-rank
problem, so they agree to rounding (tests/nav/test_scipy_oracles.py checks random and real fits
against scipy).
"""

from __future__ import annotations

import numpy as np

from pipeline.core.errors import PipelineError


def nnls(a: np.ndarray, b: np.ndarray, maxiter: int | None = None) -> tuple[np.ndarray, float]:
    """(x, ||A x - b||) with x >= 0 minimising ||A x - b||_2; ``a`` (M, N), ``b`` (M,).

    The columns are scaled to unit norm first (the same minimiser: x >= 0 is kept by a positive
    scaling), so the noise fits' designs, whose columns differ by 10^4 and more, meet one
    tolerance, 10 eps max(M, N) ||b|| on the gradient A^T r. A column that rounding alone makes
    look improving (its least-squares coefficient comes out <= 0 the moment it joins) is set
    aside until the solution next changes, as in Lawson & Hanson's step 6. ``maxiter``: steps
    allowed (default 3 N, as scipy's); more raises PipelineError.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    m, n = a.shape
    limit = 3 * n if not maxiter else int(maxiter)
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0.0] = 1.0
    a_s = a / scale
    tol = 10.0 * np.finfo(float).eps * max(m, n) * max(float(np.linalg.norm(b)), 1e-300)
    y = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    aside = np.zeros(n, dtype=bool)
    w = a_s.T @ b
    it = 0
    while True:
        free = ~passive & ~aside
        if not free.any() or np.max(np.where(free, w, -np.inf)) <= tol:
            break
        j = int(np.argmax(np.where(free, w, -np.inf)))
        passive[j] = True
        first = True
        while True:
            it += 1
            if it > limit:
                raise PipelineError(f"nnls: no solution in {limit} steps")
            z = np.zeros(n)
            z[passive] = np.linalg.lstsq(a_s[:, passive], b, rcond=None)[0]
            if np.all(z[passive] > 0.0):
                break
            if first and z[j] <= 0.0:  # j only looked improving: set it aside
                passive[j] = False
                aside[j] = True
                z = y
                break
            # step from y (feasible) towards z until the first coefficient that z would make
            # negative reaches 0 (y - z > 0 there unless both are 0: then no step); it leaves,
            # set to 0 exactly: y + alpha (z - y) leaves it at rounding (2e-16), still > 0, and
            # the loop would take the same step again and again until the step limit
            bad = passive & (z <= 0.0)
            gap = y[bad] - z[bad]
            steps = np.where(gap > 0.0, y[bad] / np.where(gap > 0.0, gap, 1.0), 0.0)
            first_out = int(np.flatnonzero(bad)[np.argmin(steps)])
            y = y + float(steps.min()) * (z - y)
            y[first_out] = 0.0
            passive &= y > 0.0
            y[~passive] = 0.0
            first = False
        if z is not y:
            aside[:] = False
        y = z
        w = a_s.T @ (b - a_s @ y)
    x = y / scale
    return x, float(np.linalg.norm(a @ x - b))
