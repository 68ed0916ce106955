"""Structural analysis of a design triple and the choice of design method.

Checks the assumptions of thesis §4.2 (controllability, rank(CB) = m), computes the invariant
(transmission) zeros of square and non-square triples (Rosenbrock pencil via Slycot ``AB08ND``),
the Kimura–Davison condition p + m' + r - 1 >= n on the working triple (§4.4) and recommends the
static (Chapter 4), compensator (Chapter 5) or observer-based (Chapter 6) design.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .canonical import CanonicalForm, canonical_form, rank_tol
from .defaults import ZERO_TOL
from .errors import StructureError
from .formatting import format_complex
from .safe_io import expect
from .triple import DesignTriple

__all__ = ["Analysis", "analyze", "invariant_zeros", "is_controllable", "is_observable",
           "require_regular_form_assumptions"]



def _pbh_rank_ok(A: np.ndarray, M: np.ndarray, *, rtol: float) -> bool:
    """PBH test: rank [A - λI, M] = n at every eigenvalue λ of A."""
    n = A.shape[0]
    scale = max(np.linalg.norm(A, 2), np.linalg.norm(M, 2), 1.0)
    for lam in np.linalg.eigvals(A):
        pencil = np.hstack([A - lam * np.eye(n), M]) / scale
        sv = np.linalg.svd(pencil, compute_uv=False)
        if sv[n - 1] <= rtol:
            return False
    return True


def is_controllable(A: np.ndarray, B: np.ndarray, *, rtol: float = 1e-9) -> bool:
    """Whether (A, B) is completely controllable (PBH rank test)."""
    return _pbh_rank_ok(np.asarray(A, float), np.asarray(B, float), rtol=rtol)


def is_observable(A: np.ndarray, C: np.ndarray, *, rtol: float = 1e-9) -> bool:
    """Whether (A, C) is completely observable (PBH rank test on the dual pair)."""
    return _pbh_rank_ok(np.asarray(A, float).T, np.asarray(C, float).T, rtol=rtol)


def invariant_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | None = None) -> np.ndarray:
    """Invariant zeros of (A, B, C, D), square or not (Slycot ``AB08ND``).

    The invariant zeros are the finite λ at which the Rosenbrock system matrix
    [[λI - A, -B], [C, D]] loses normal rank; they include decoupling zeros (an unobservable
    or uncontrollable mode is an invariant zero), as the thesis's canonical form counts them.
    """
    try:
        from slycot import ab08nd
    except ImportError as exc:  # pragma: no cover - slycot is a hard dependency
        raise StructureError(
            "the zeros of non-square triples need slycot: pip install slycot"
        ) from exc
    import scipy.linalg as sla

    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    D = np.zeros((p, m)) if D is None else np.asarray(D, float)
    out = ab08nd(n, m, p, A, B, C, D)
    nu = out[0]
    if nu == 0:
        return np.zeros(0, dtype=complex)
    z = sla.eigvals(out[8][:nu, :nu], out[9][:nu, :nu])
    z = z[np.isfinite(z)].astype(complex)
    return np.sort_complex(z)


@dataclass(frozen=True)
class Analysis:
    """What a triple allows, with the method it recommends and why.

    Attributes
    ----------
    n, m, p : int
        States, inputs, outputs.
    controllable, observable : bool
    rank_CB : int
    invariant_zeros : ndarray of complex
    minimum_phase : bool
        All invariant zeros strictly in the left half plane.
    r : int or None
        Invariant zeros counted by the canonical form (None when rank(CB) < m).
    m_prime : int or None
        rank(A122) of eq. 4.59 (None when rank(CB) < m).
    kimura_davison : bool or None
        p + m' + r - 1 >= n on the working triple; None when the canonical form does not
        exist (rank(CB) < m).
    method : str
        ``static``, ``compensator``, ``observer`` or ``none``.
    reason : str
        One sentence saying why.
    open_loop_poles : ndarray of complex
    """

    n: int
    m: int
    p: int
    controllable: bool
    observable: bool
    rank_CB: int
    invariant_zeros: np.ndarray
    minimum_phase: bool
    r: int | None
    m_prime: int | None
    kimura_davison: bool | None
    method: str
    reason: str
    open_loop_poles: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (complex numbers as ``[re, im]`` pairs) for ``flightsmc.design/1``."""
        return {
            "n": self.n,
            "m": self.m,
            "p": self.p,
            "controllable": self.controllable,
            "observable": self.observable,
            "rank_CB": self.rank_CB,
            "invariant_zeros": complex_pairs(self.invariant_zeros),
            "minimum_phase": self.minimum_phase,
            "r": self.r,
            "m_prime": self.m_prime,
            "kimura_davison": self.kimura_davison,
            "method": self.method,
            "reason": self.reason,
            "open_loop_poles": complex_pairs(self.open_loop_poles),
        }

    def summary(self) -> str:
        """A few human-readable lines for the terminal."""
        zeros = format_complex(self.invariant_zeros, 6)
        kd = {True: "holds", False: "fails", None: "not applicable"}[self.kimura_davison]
        lines = [
            f"n={self.n} states, m={self.m} inputs, p={self.p} outputs",
            f"controllable: {self.controllable}   observable: {self.observable}   rank(CB)={self.rank_CB}",
            f"invariant zeros: {zeros}   minimum phase: {self.minimum_phase}",
            f"Kimura-Davison on the working triple (p + m' + r - 1 >= n): {kd}"
            + ("" if self.m_prime is None else f"  (m'={self.m_prime}, r={self.r})"),
            f"recommended method: {self.method} - {self.reason}",
        ]
        return "\n".join(lines)


def complex_pairs(values: Any) -> list[list[float]]:
    """Complex numbers as ``[re, im]`` pairs (the JSON convention of ARCHITECTURE.md)."""
    return [[float(np.real(v)), float(np.imag(v))] for v in np.atleast_1d(np.asarray(values, dtype=complex))]


def analyze(triple: DesignTriple, *, rtol: float = 1e-9) -> Analysis:
    """Structural analysis of a triple and the recommended design method.

    Parameters
    ----------
    triple : DesignTriple
    rtol : float
        Relative tolerance of rank decisions.

    Returns
    -------
    Analysis
    """
    expect(triple, DesignTriple, "triple", StructureError, hint="load one with load_triple or flightsmc.linearize")
    A, B, C, D = triple.A, triple.B, triple.C, triple.D
    n, m, p = triple.n, triple.m, triple.p
    controllable = is_controllable(A, B, rtol=rtol)
    observable = is_observable(A, C, rtol=rtol)
    rank_CB = rank_tol(C @ B, rtol=rtol)
    zeros = invariant_zeros(A, B, C, D)
    minimum_phase = bool(np.all(zeros.real < -ZERO_TOL))
    cf: CanonicalForm | None = None
    if rank_CB == m and p >= m:
        try:
            cf = canonical_form(A, B, C, rtol=rtol)
        except StructureError:
            cf = None
    kd = cf.kimura_davison if cf is not None else None

    unstable = [z for z in zeros if z.real >= -ZERO_TOL]
    if not controllable:
        method, reason = "none", "(A, B) is not controllable, so no sliding surface can make every mode stable"
    elif rank_CB == 0:
        method, reason = "none", "CB = 0: no output has relative degree one, so s = Fy cannot be driven by u"
    elif p < m:
        method, reason = "none", f"fewer outputs (p={p}) than inputs (m={m}): drop inputs or add measurements"
    elif rank_CB < m:
        method, reason = "observer", (
            f"rank(CB)={rank_CB} < m={m}: the static and compensator designs need rank(CB)=m, "
            "the observer-based design (§6.6) does not"
        )
    elif not minimum_phase:
        method, reason = "observer", (
            "invariant zero(s) " + format_complex(unstable, 6)
            + " are not in the open left half plane and would appear among the sliding poles, "
            "so an observer-based compensator (Chapter 6) is needed"
        )
    elif kd:
        if cf is not None and cf.square:
            reason = "square plant with stable zeros: the sliding poles are the invariant zeros (§4.5)"
        else:
            reason = "zeros are stable and the working triple satisfies Kimura-Davison (p + m' + r - 1 >= n)"
        method = "static"
    else:
        assert cf is not None
        deficit = n - (p + cf.m_prime + cf.r - 1)
        method, reason = "compensator", (
            f"zeros are stable but Kimura-Davison fails on the working triple (p + m' + r - 1 = "
            f"{p + cf.m_prime + cf.r - 1} < n = {n}, short by {deficit}); a dynamic compensator "
            "adds the missing design freedom (Chapter 5)"
        )
    return Analysis(
        n=n, m=m, p=p, controllable=controllable, observable=observable, rank_CB=rank_CB,
        invariant_zeros=zeros, minimum_phase=minimum_phase,
        r=None if cf is None else cf.r, m_prime=None if cf is None else cf.m_prime,
        kimura_davison=kd, method=method, reason=reason,
        open_loop_poles=np.sort_complex(np.linalg.eigvals(A)),
    )


def require_regular_form_assumptions(an: Analysis, *, method: str, zeros_effect: str) -> None:
    """Refuse a triple that breaks what the static and compensator designs assume (§4.2, §5.2).

    Assumption A1 ((A, B) controllable), p >= m, assumption A2 (rank(CB) = m) and stable invariant
    zeros; ``zeros_effect`` says, for the message, what unstable zeros would do in ``method``.

    Raises
    ------
    StructureError
        Naming the condition that fails and the method to try instead.
    """
    if not an.controllable:
        raise StructureError(f"(A, B) is not controllable (assumption A1 of §4.2, needed by the {method} design): "
                             "remove uncontrollable states or add inputs")
    if an.p < an.m:
        raise StructureError(f"p={an.p} outputs < m={an.m} inputs: the {method} design needs p >= m")
    if an.rank_CB < an.m:
        raise StructureError(
            f"rank(CB)={an.rank_CB} < m={an.m} (assumption A2 of §4.2): the static and compensator "
            "designs need rank(CB)=m; try method='observer' or outputs with relative degree one"
        )
    if not an.minimum_phase:
        zeros = format_complex([z for z in an.invariant_zeros if z.real >= -ZERO_TOL], 6)
        raise StructureError(f"invariant zero(s) {zeros} are not stable; {zeros_effect}: try method='observer' "
                             "(Chapter 6)")
