"""REML variance components against their truth, REML's information bound and its likelihood."""

from __future__ import annotations

import math

import numpy as np

from pipeline.nav.coloured import window_mean_shapes
from pipeline.nav.variance_components import reml_components, restricted_projector

N_ROWS = 40


def _problem(rng: np.random.Generator) -> tuple[np.ndarray, list[np.ndarray]]:
    """40 measurements of 4 unknowns (a constant and three random columns); shapes: the means
    of a random walk and of flicker over 40 windows of 4 s every 5 s (what the multi-position
    fit meets, one axis), each scaled to a trace of 40."""
    t = np.arange(N_ROWS) * 5.0
    x = np.column_stack([np.ones(N_ROWS), rng.standard_normal((N_ROWS, 3))])
    flick, walk = window_mean_shapes(t, t + 4.0, 1.0, t[-1] + 4.0)
    return x, [walk / np.trace(walk) * N_ROWS, flick / np.trace(flick) * N_ROWS]


def _restricted_likelihood(x: np.ndarray, r: np.ndarray, shapes: list[np.ndarray],
                           s: np.ndarray) -> float:
    v = np.eye(len(r)) + sum(si * q for si, q in zip(s, shapes, strict=True))
    p, half_logdet = restricted_projector(x / np.linalg.norm(x, axis=0), v)
    return half_logdet - 0.5 * float(r @ p @ r)


def test_reml_recovers_a_random_walk_within_its_information_bound() -> None:
    # V = I + 3 Q_walk, one component. 60 draws: their mean is within 4 standard errors of
    # the truth, the standard error from REML's information at the truth, var(s) =
    # 2 / tr(P Q P Q) (P the restricted projector there; 2.4 here), over sqrt(60).
    rng = np.random.default_rng(7)
    x, shapes = _problem(rng)
    truth = 3.0
    v = np.eye(N_ROWS) + truth * shapes[0]
    root = np.linalg.cholesky(v)
    p, _ = restricted_projector(x, v)
    pq = p @ shapes[0]
    sd = math.sqrt(2.0 / float(np.sum(pq * pq.T)))
    draws = np.array([reml_components(x, x @ rng.standard_normal(4)
                                      + root @ rng.standard_normal(N_ROWS), shapes[:1])[0]
                      for _ in range(60)])
    assert np.all(draws >= 0.0)
    assert abs(draws.mean() - truth) < 4.0 * sd / math.sqrt(len(draws))


def test_two_components_land_on_the_restricted_likelihoods_maximum() -> None:
    # The walk and a flicker that is absent: each estimate is >= 0 and its restricted
    # likelihood is at least that of the best walk alone (the flicker at its bound, 0) and of
    # the nearby points of a grid: a constrained step that solved ||F s - rhs|| instead of
    # the quadratic model stopped short of it in most draws.
    rng = np.random.default_rng(8)
    x, shapes = _problem(rng)
    root = np.linalg.cholesky(np.eye(N_ROWS) + 3.0 * shapes[0])
    for _ in range(8):
        r = root @ rng.standard_normal(N_ROWS)
        both = reml_components(x, r, shapes)
        alone = reml_components(x, r, shapes[:1])[0]
        assert np.all(both >= 0.0)
        best = _restricted_likelihood(x, r, shapes, both)
        assert best >= _restricted_likelihood(x, r, shapes, np.array([alone, 0.0])) - 1e-9
        for step in ([0.05, 0.0], [-0.05, 0.0], [0.0, 0.05], [0.0, -0.05]):
            near = np.maximum(both + np.array(step) * (1.0 + both), 0.0)
            assert best >= _restricted_likelihood(x, r, shapes, near) - 1e-9


def test_white_residuals_show_no_component_in_most_draws() -> None:
    # V = I: the restricted likelihood's maximum sits at the boundary (both zero) in about
    # half the draws or more, and the mean estimate is small against the walk's 3 above.
    rng = np.random.default_rng(9)
    x, shapes = _problem(rng)
    draws = np.array([reml_components(x, rng.standard_normal(N_ROWS), shapes)
                      for _ in range(30)])
    assert np.mean(np.all(draws == 0.0, axis=1)) > 0.3
    assert np.all(draws.mean(axis=0) < 0.5)
