"""The search every flight tuning runs: Nelder–Mead that compares costs with a tolerance, from a start on a grid.

A tuned design must be the same design on any machine: a linearisation that another processor rounds
differently, or a BLAS kernel that sums in another order, moves every cost by a relative 1e-12 to 1e-9. The
simplex method generates its points from the simplex alone; costs enter only through comparisons (which vertex
is worst, whether a reflection beats it). A comparison made exactly (scipy's ``minimize``) flips wherever two
costs are equal to their last digits, as they are along every flat valley of a tuning cost, and from there
the search walks elsewhere (the main job's observer tuning ended at costs 69.6 and 70.1, with disk phase margins
55.7° and 45.3°, from linearisations 1e-9 apart). Here two costs within :data:`RTOL` of each other are equal
(:func:`better`, :func:`tied_ranks`), so a rounding flips a comparison only where two costs differ by about the
tolerance itself; and the search starts on a grid of its parameters' scales (:func:`snapped`), so that a first
design that another rounding moves a little is, almost always, the same start. The path, and with it the design,
is then the same sequence of points on both machines.

The method is the adaptive Nelder–Mead of Gao & Han (Comput. Optim. Appl. 51, 2012), coefficients for n
parameters: reflection 1, expansion 1 + 2/n, contraction 0.75 - 1/(2n), shrink 1 - 1/n.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["RTOL", "INFEASIBLE", "GRID", "SearchResult", "tied_ranks", "better", "simplex_search", "best_start",
           "search_scale", "snapped"]

#: Relative tolerance within which two costs are the same to the search (well above what rounding does to a
#: cost, 1e-12-1e-9, and well below what a designer would call a better design).
RTOL = 1e-6
#: The cost of an infeasible candidate (an unstable or too slowly decaying loop), times 1 + its violation: above
#: any feasible cost, so that a search never prefers one.
INFEASIBLE = 1e9
#: Violations v of infeasible candidates (cost INFEASIBLE (1 + v)) within this fraction of each other are the same
#: to the search: coarser than :data:`RTOL` (an unstable loop's spectral radius can move by the square root of a
#: rounding, a nearly defective eigenvalue), and relative, so that a search approaching a constraint's wall from
#: outside keeps telling nearer from farther until it crosses.
INFEASIBLE_RTOL = 1e-4
#: A search starts on a grid of this fraction of each parameter's scale (:func:`snapped`): coarse against what a
#: first design's own search leaves to rounding (2.4e-4 in the main job's K_s, whose scale is 0.25).
GRID = 2.0**-3


@dataclass(frozen=True)
class SearchResult:
    """The best point a search met, its cost and how many costs it evaluated."""

    x: np.ndarray
    cost: float
    evaluations: int


def _tol(value: float) -> float:
    if value >= INFEASIBLE:
        return INFEASIBLE_RTOL * (value - INFEASIBLE) + RTOL
    return RTOL * max(abs(value), 1.0)


def better(a: float, b: float) -> bool:
    """Whether cost ``a`` is below ``b`` by more than the tolerance (:data:`RTOL` of the larger of |b| and 1; for an
    infeasible ``b``, :data:`INFEASIBLE_RTOL` of its violation). A non-finite ``a`` is never better."""
    return bool(np.isfinite(a) and (not np.isfinite(b) or a < b - _tol(b)))


def tied_ranks(values: Sequence[float]) -> np.ndarray:
    """Ranks of ``values`` (0 best) in which each value within the tolerance of its group's least is tied with it.

    Groups are anchored at their least value, not chained: a run of values each within the tolerance of the
    last is split where it leaves the anchor's. Non-finite values rank last, tied.
    """
    v = np.where(np.isfinite(values), np.asarray(values, float), np.inf)
    order = np.argsort(v, kind="stable")
    ranks = np.empty(v.size)
    rank, anchor = 0, None
    for k, i in enumerate(order):
        if anchor is None or (np.isfinite(v[i]) and better(anchor, v[i])) or (np.isinf(v[i]) and np.isfinite(anchor)):
            rank, anchor = k, v[i]
        ranks[i] = rank
    return ranks


def search_scale(x: np.ndarray, *, fraction: float = 0.2, least: float = 0.1) -> np.ndarray:
    """Each parameter's scale: ``fraction`` of its magnitude, at least ``least``, rounded to a power of 2 (so that
    starts a rounding apart have the same scale, and with it the same grid)."""
    raw = np.maximum(fraction * np.abs(np.asarray(x, float)), least)
    return np.exp2(np.round(np.log2(raw)))


def snapped(x: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """``x`` on the grid of :data:`GRID` times ``scale``."""
    step = GRID * np.asarray(scale, float)
    return np.round(np.asarray(x, float) / step) * step


def best_start(cost: Callable[[np.ndarray], float], starts: Sequence[np.ndarray]) -> SearchResult:
    """The first of ``starts`` whose cost no other beats by more than the tolerance."""
    best = None
    for x in starts:
        J = float(cost(np.asarray(x, float)))
        if best is None or better(J, best.cost):
            best = SearchResult(np.asarray(x, float), J, 0)
    assert best is not None, "best_start needs at least one start"
    return SearchResult(best.x, best.cost, len(starts))


def simplex_search(cost: Callable[[np.ndarray], float], start: SearchResult, scale: np.ndarray, evals: int, *,
                   step: float = 0.25, xtol: float = 1e-4) -> SearchResult:
    """Minimise ``cost`` by the adaptive Nelder–Mead method (module notes) from ``start`` (its cost known).

    Parameters
    ----------
    cost : callable
        ``cost(x) -> float``; a very large value marks an infeasible point.
    start : SearchResult
        The first vertex and its cost; the others are ``start.x + step * scale_i e_i``.
    scale : ndarray
        Each parameter's scale: the initial simplex's edges and the unit of ``xtol``.
    evals : int
        Most cost evaluations.
    step : float
        Initial edge length in units of ``scale``.
    xtol : float
        Stop when every vertex is within ``xtol`` scales of the best and their costs are tied.

    Returns
    -------
    SearchResult
        The best vertex (the start when none beats it by the tolerance).
    """
    x0 = np.asarray(start.x, float)
    scale = np.asarray(scale, float)
    n = x0.size
    rho, chi, psi, sigma = 1.0, 1.0 + 2.0 / n, 0.75 - 1.0 / (2.0 * n), 1.0 - 1.0 / n
    sim = np.vstack([x0, x0 + step * np.diag(scale)])
    f = np.empty(n + 1)
    f[0] = start.cost
    for i in range(1, n + 1):
        f[i] = float(cost(sim[i]))
    nfev = n

    def order() -> None:
        idx = np.argsort(tied_ranks(f), kind="stable")
        sim[:] = sim[idx]
        f[:] = f[idx]

    order()
    while nfev < evals:
        if np.max(np.abs(sim[1:] - sim[0]) / scale) <= xtol and not any(better(f[0], fi) for fi in f[1:]):
            break
        centre = np.mean(sim[:-1], axis=0)
        xr = centre + rho * (centre - sim[-1])
        fr = float(cost(xr))
        nfev += 1
        shrink = False
        if better(fr, f[0]):
            xe = centre + rho * chi * (centre - sim[-1])
            fe = float(cost(xe))
            nfev += 1
            sim[-1], f[-1] = (xe, fe) if better(fe, fr) else (xr, fr)
        elif better(fr, f[-2]):
            sim[-1], f[-1] = xr, fr
        else:
            outside = better(fr, f[-1])
            xc = centre + psi * rho * (centre - sim[-1]) if outside else centre - psi * (centre - sim[-1])
            fc = float(cost(xc))
            nfev += 1
            if (not better(fr, fc)) if outside else better(fc, f[-1]):
                sim[-1], f[-1] = xc, fc
            else:
                shrink = True
        if shrink:
            for i in range(1, n + 1):
                sim[i] = sim[0] + sigma * (sim[i] - sim[0])
                f[i] = float(cost(sim[i]))
            nfev += n
        order()
    return SearchResult(sim[0].copy(), float(f[0]), nfev)
