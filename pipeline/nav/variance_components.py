"""Variance components of a linear least-squares problem by restricted maximum likelihood.

The multi-position fit (:mod:`pipeline.nav.multiposition`) whitens its measurements by their
white noise, so their covariance is I plus what the coloured terms add: V = I + sum_j s_j Q_j
with known shapes Q_j (the covariances that one unit of each term's coefficient squared gives,
:func:`pipeline.nav.coloured.window_mean_shapes` carried through the fit's sensitivities) and
unknown s_j >= 0. The record shows the s_j only in what the fit leaves: the residual's part
outside the design's column space. REML (Patterson & Thompson 1971) is the likelihood of that
part alone, so the coefficients the fit absorbs do not bias the s_j down (as a plain maximum
likelihood or the chi-square of the residual would). Its equations, with
P = V^-1 - V^-1 X (X^T V^-1 X)^-1 X^T V^-1,

    tr(P Q_i) = r^T P Q_i P r,     i.e.  sum_j tr(P Q_i P Q_j) s_j = r^T P Q_i P r - tr(P Q_i P)

(since P V P = P), are solved by Fisher scoring: the linear system at the current s, solved
for s >= 0 as the quadratic model it is the minimum of (non-negative least squares,
:func:`pipeline.nav.nnls.nnls`, on its Cholesky factor), each step halved until the
restricted likelihood rises, repeated until s settles (Searle, Casella & McCulloch, *Variance
Components*, 1992, §6.3 and §11.3: the iterated MINQUE is REML's scoring step).
"""

from __future__ import annotations

import numpy as np

from pipeline.nav.nnls import nnls

#: Scoring steps at most, and the relative change of every component that ends them.
MAX_STEPS = 60
STEP_TOLERANCE = 1e-4
#: Halvings of a step that does not raise the restricted likelihood, at most.
MAX_HALVINGS = 30
#: Singular values of the whitened design below this fraction of the largest are its null
#: space (as the fit's own solve, :func:`pipeline.nav.multiposition._solve`).
RANK_TOLERANCE = 1e-10


def restricted_projector(x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    """(P, l): P = V^-1 - V^-1 X (X^T V^-1 X)^+ X^T V^-1 (R, R), by the SVD of V^-1/2 X, and
    the restricted log-likelihood of the residual r up to a constant, without its r^T P r:
    l = -(log det V + log det+ (X^T V^-1 X)) / 2. ``x`` should have columns of comparable norm
    (the caller scales them once: the fit's designs span ten decades between columns)."""
    lam, u = np.linalg.eigh(v)
    root_inv = (u / np.sqrt(lam)) @ u.T
    uz, s, _ = np.linalg.svd(root_inv @ x, full_matrices=False)
    keep = s > s[0] * RANK_TOLERANCE
    basis = uz[:, keep]
    logdet = float(np.sum(np.log(lam)) + 2.0 * np.sum(np.log(s[keep])))
    return root_inv @ (root_inv - basis @ (basis.T @ root_inv)), -0.5 * logdet


def _covariance(s: np.ndarray, shapes: list[np.ndarray]) -> np.ndarray:
    """I + sum_j s_j Q_j."""
    out = np.eye(shapes[0].shape[0])
    for sj, q in zip(s, shapes, strict=True):
        out = out + sj * q
    return out


def _scoring_target(fisher: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """argmin over s >= 0 of s^T F s / 2 - s^T rhs, the scoring step's quadratic model kept
    non-negative: with F = L L^T it is the least-squares problem ||L^T s - L^-1 rhs|| (not
    ||F s - rhs||, whose constrained minimiser differs once a bound is active). A ridge of
    1e-12 of F's trace keeps L finite when two shapes are nearly the same."""
    ridge = 1e-12 * max(float(np.trace(fisher)), 1e-300)
    low = np.linalg.cholesky(fisher + ridge * np.eye(len(rhs)))
    target, _ = nnls(low.T, np.linalg.solve(low, rhs))
    return target


def reml_components(x: np.ndarray, r: np.ndarray, shapes: list[np.ndarray]) -> np.ndarray:
    """The s_j >= 0 of V = I + sum_j s_j Q_j (module docstring) that the residual ``r`` of the
    least-squares fit of design ``x`` (R, F) shows, both whitened by the white noise.

    Each scoring step is halved until it raises the restricted likelihood (a full step can
    overshoot and oscillate when the residual shows the terms strongly); a convex combination
    of non-negative components stays non-negative.

    Args:
        x: (R, F) design (the fit's Jacobian over its free parameters).
        r: (R,) residual at the fit (any vector with the same part outside x's columns).
        shapes: the Q_j, each (R, R) symmetric positive semi-definite.

    Returns:
        (J,) the components, in the units that make ``s_j Q_j`` a covariance of ``r``.
    """
    n_rows = len(r)
    norm = np.linalg.norm(x, axis=0)
    x = x / np.where(norm > 0.0, norm, 1.0)
    scale = np.array([max(float(np.trace(q)) / n_rows, 1e-300) for q in shapes])
    q_unit = [q / c for q, c in zip(shapes, scale, strict=True)]
    s = np.zeros(len(shapes))
    p, half_logdet = restricted_projector(x, _covariance(s, q_unit))
    like = half_logdet - 0.5 * float(r @ p @ r)
    for _ in range(MAX_STEPS):
        pr = p @ r
        pq = [p @ q for q in q_unit]
        fisher = np.array([[float(np.sum(a * b.T)) for b in pq] for a in pq])
        rhs = np.array([float(pr @ q @ pr) - float(np.sum(a * p.T)) for a, q
                        in zip(pq, q_unit, strict=True)])
        target = _scoring_target(fisher, rhs)
        # settled when the full scoring step is below the tolerance (a halved one says nothing)
        if np.all(np.abs(target - s) <= STEP_TOLERANCE * np.maximum(np.abs(target), 1e-3)):
            return target / scale
        trial = target
        for _ in range(MAX_HALVINGS):
            p_t, half_t = restricted_projector(x, _covariance(trial, q_unit))
            like_t = half_t - 0.5 * float(r @ p_t @ r)
            if like_t >= like:
                break
            trial = 0.5 * (s + trial)
        else:
            break  # no step raises the likelihood: at its maximum to round-off
        s, p, like = trial, p_t, like_t
    return s / scale


__all__ = ["reml_components", "restricted_projector"]
