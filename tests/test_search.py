"""The flight tunings' search (flightsmc.search): costs compared with a tolerance, so that a rounding does not move
the path; a start on a grid, so that a first design a rounding apart is the same start; and a simplex that still
finds the minimum."""

import numpy as np
import pytest
import scipy.optimize as so

from flightsmc.search import (
    INFEASIBLE,
    RTOL,
    SearchResult,
    best_start,
    better,
    search_scale,
    simplex_search,
    snapped,
    tied_ranks,
)


def test_costs_within_the_tolerance_are_tied_and_groups_are_anchored_not_chained():
    assert tied_ranks([1.0, 1.0 + 0.5 * RTOL, 1.0 + 2 * RTOL, 3.0]).tolist() == [0, 0, 2, 3]
    # 1, 1 + 0.9 tol, 1 + 1.8 tol: the third is within the tolerance of the second but not of the group's least.
    assert tied_ranks([1.0 + 1.8 * RTOL, 1.0, 1.0 + 0.9 * RTOL]).tolist() == [2, 0, 0]
    assert tied_ranks([np.nan, 2.0, np.inf]).tolist() == [1, 0, 1]  # non-finite last, tied
    assert not better(1.0, 1.0 + 0.5 * RTOL) and better(1.0, 1.0 + 2 * RTOL) and not better(np.nan, 5.0)


def test_infeasible_costs_are_compared_on_their_violation():
    """INFEASIBLE (1 + v): violations within 1e-4 of each other tie; a feasible cost beats any infeasible one."""
    cost = lambda v: INFEASIBLE * (1.0 + v)  # noqa: E731
    assert not better(cost(0.99995), cost(1.0)) and better(cost(0.999), cost(1.0))
    assert better(cost(1e-6), cost(2e-6))  # near the wall, nearer is still better: the search can cross it
    assert better(1e6, cost(1e-12))


def _rosen(x):
    return float(so.rosen(x))


def test_the_path_does_not_move_when_every_cost_moves_by_a_rounding():
    """Rosenbrock in 6 dimensions, its every cost scaled by 1 + 1e-10 r(x) (r a fixed pseudo-random function of
    the point, in [-1, 1]): the search visits the same points and ends at the same x, to the bit."""
    def rounded(x):
        r = np.sin(1e4 * np.sum(x * np.arange(1, x.size + 1)))
        return _rosen(x) * (1.0 + 1e-10 * r)

    start = np.full(6, -1.2)
    runs = [simplex_search(f, SearchResult(start, f(start), 1), search_scale(start), 2000) for f in (_rosen, rounded)]
    assert runs[0].evaluations == runs[1].evaluations
    assert np.array_equal(runs[0].x, runs[1].x)
    assert runs[0].cost < 1e-2 * _rosen(start)


def test_the_simplex_finds_a_quadratic_minimum():
    """A convex quadratic with minimum 0 at x* (condition number 100): the search ends within 1e-3 of x*."""
    x_star = np.array([0.3, -1.2, 2.0, 0.05])
    H = np.diag([1.0, 10.0, 50.0, 100.0])
    f = lambda x: float((x - x_star) @ H @ (x - x_star))  # noqa: E731
    start = np.zeros(4)
    r = simplex_search(f, SearchResult(start, f(start), 1), search_scale(start), 4000, xtol=1e-6)
    assert np.max(np.abs(r.x - x_star)) < 1e-3 and r.cost < 1e-6


def test_starts_a_rounding_apart_are_the_same_start():
    x = np.array([3.7031, 0.5702, -0.0003, 0.8874, -0.9011])
    moved = x * (1.0 + 1e-6 * np.array([1.0, -1.0, 1.0, 1.0, -1.0]))
    assert np.array_equal(search_scale(x), search_scale(moved))
    assert np.array_equal(snapped(x, search_scale(x)), snapped(moved, search_scale(moved)))
    chosen = best_start(lambda z: float(np.sum(z**2)), [np.ones(2), np.ones(2) * (1 + 1e-9), np.zeros(2)])
    assert np.array_equal(chosen.x, np.zeros(2)) and chosen.evaluations == 3
    tie = best_start(lambda z: 1.0 + 1e-9 * float(z[0]), [np.array([1.0]), np.array([0.0])])
    assert tie.x.tolist() == [1.0]  # within the tolerance: the first start is kept


@pytest.mark.parametrize("bad", [np.inf, np.nan])
def test_a_non_finite_cost_is_never_taken(bad):
    """A cost that returns inf or NaN beyond |x| > 1 never becomes the search's best point."""
    f = lambda x: bad if np.max(np.abs(x)) > 1.0 else float(np.sum((x - 2.0) ** 2))  # noqa: E731
    start = np.zeros(3)
    r = simplex_search(f, SearchResult(start, f(start), 1), search_scale(start), 500)
    assert np.isfinite(r.cost) and np.max(np.abs(r.x)) <= 1.0
