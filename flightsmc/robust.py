"""Robust (normal-matrix) pole placement and the robustness measures of thesis §4.6.

The sliding motion of an output-feedback sliding-mode controller is governed by a closed loop

.. math::  A_c = A_q - B_q K_q C_q                                    \\qquad (4.66)

of a *working triple* :math:`(A_q, B_q, C_q)` (§4.6.1). Eigenvalues of a normal matrix are the
least sensitive to perturbations of its entries, so :math:`K_q` is chosen to put every eigenvalue
of :math:`A_c` inside a user region *and* to make :math:`A_c` as nearly normal as possible.

Two searches are run and the better result (smaller eigenvector condition number :math:`K(W)`
among those strictly inside the region) is returned:

``normal_lyapunov`` (thesis Theorem 4.1, eq. 4.64–4.74, Appendix C.1)
    For :math:`P > 0` and :math:`Q = Q^T > 0` the equation :math:`P^T A_c + A_c P = -Q` (4.64)
    has a unique solution, and it is symmetric negative definite. Writing it for
    :math:`A_c = A_q - B_q K_q C_q` gives the linear equation :math:`Y(P)\\,rsK_q = rsQ_q(P, Q)`
    (4.67–4.68), solved for :math:`K_q` in the least-squares sense (4.72, 4.74); :math:`P` and
    :math:`Q` are then moved by Levenberg–Marquardt (C.3) to minimise the residual (4.73). A zero
    residual means the closed loop *is* the symmetric negative-definite solution, hence normal.
``eigvec_condition``
    Direct minimisation, over :math:`K_q`, of the Frobenius robustness measure
    :math:`\\nu(A_c)` (§4.6.2 item 5) through the eigenvalue condition numbers
    :math:`\\kappa_i` (:math:`\\nu^2 = n\\sum_i \\kappa_i^2`), with a penalty that keeps the poles
    in the region and a small gain penalty ``gain_weight * ||K||_F**2``.

Both use analytic Jacobians (eigenvalue/eigenvector perturbation theory for the second, the
derivative of the least-squares solution for the first), so a working triple of 8 states takes
a fraction of a second.

References
----------
.. [1] Thesis *Robust Sliding Mode Control Using Output Information*, §4.6 and Appendix C.1, C.3.
.. [2] W. Changsheng, "Robust pole assignment ... normal matrix", thesis ref. [17].
.. [3] J. Kautsky, N. K. Nichols and P. Van Dooren, "Robust pole assignment in linear state
   feedback", Int. J. Control 41 (1985) 1129–1155 (thesis ref. [68]).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike
from scipy.signal import place_poles

from .errors import DesignError, RegionError
from .formatting import format_complex

__all__ = [
    "DEFAULT_REGION",
    "OutputFeedbackPlacement",
    "PoleRegion",
    "RobustnessMeasures",
    "StateFeedbackPlacement",
    "place_output_feedback",
    "place_state_feedback",
    "robustness_measures",
]

_EPS = np.finfo(float).eps
_KAPPA_CAP = 1e12  # eigenvalue condition numbers are clipped here inside the optimiser


# --------------------------------------------------------------------------------------------
# Pole regions
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PoleRegion:
    """A region of the complex plane for closed-loop poles (units: rad/s).

    A pole :math:`\\lambda = x + iy` is inside when every bound that is set holds:

    - ``re_max``: :math:`x \\le` re_max (a decay-rate margin; required, must be < 0),
    - ``re_min``: :math:`x \\ge` re_min (keeps modes slower than the sampling allows),
    - ``abs_max``: :math:`|\\lambda| \\le` abs_max (natural frequency bound),
    - ``zeta_min``: :math:`-x \\ge \\zeta_{min} |\\lambda|` (damping sector, 0 <= zeta_min < 1).

    This is the "range of eigenvalues" the user supplies in step 2 of the design procedure of
    thesis §4.8. The class attribute ``PoleRegion.DEFAULT`` is :data:`DEFAULT_REGION`.

    Parameters
    ----------
    re_max, re_min, abs_max, zeta_min : float or None
        Bounds; ``None`` leaves that bound unset.
    """

    re_max: float | None = None
    re_min: float | None = None
    abs_max: float | None = None
    zeta_min: float | None = None

    KEYS: ClassVar[tuple[str, ...]] = ("re_max", "re_min", "abs_max", "zeta_min")
    DEFAULT: ClassVar[PoleRegion]

    @classmethod
    def parse(cls, text: str) -> PoleRegion:
        """Parse ``"re_max=-0.45,abs_max=0.8"`` into a validated region.

        Parameters
        ----------
        text : str
            Comma-separated ``key=number`` pairs; keys are optional and unordered, each at most
            once. Valid keys: ``re_max``, ``re_min``, ``abs_max``, ``zeta_min``.

        Returns
        -------
        PoleRegion
            The region, already checked by :meth:`validate`.

        Raises
        ------
        RegionError
            On an unknown key, a repeated key, a missing ``=`` or a value that is not a finite
            number (the message names the key and lists the valid keys), or when the region is
            empty (see :meth:`validate`).
        """
        valid = ", ".join(cls.KEYS)
        if not isinstance(text, str) or not text.strip():
            raise RegionError(
                f"pole region: expected 'key=value' pairs such as 're_max=-0.5,abs_max=20', got "
                f"{text!r}; valid keys are {valid}"
            )
        values: dict[str, float] = {}
        for item in text.split(","):
            item = item.strip()
            if not item:
                continue
            key, sep, raw = item.partition("=")
            key, raw = key.strip(), raw.strip()
            if key not in cls.KEYS:
                raise RegionError(
                    f"pole region {text!r}: unknown key {key!r}; valid keys are {valid}"
                )
            if not sep:
                raise RegionError(
                    f"pole region {text!r}: key {key!r} has no value; write {key}=<number> "
                    f"(valid keys are {valid})"
                )
            if key in values:
                raise RegionError(f"pole region {text!r}: key {key!r} given twice; give it once")
            try:
                value = float(raw)
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise RegionError(
                    f"pole region {text!r}: {key} expects a finite number, got {raw!r} "
                    f"(valid keys are {valid})"
                )
            values[key] = value
        region = cls(**values)
        region.validate()
        return region

    def validate(self) -> None:
        """Check that the region is a non-empty set in the open left half plane.

        Once the real segment ``[max(re_min, -abs_max), re_max]`` has positive length, a damping
        sector with ``zeta_min < 1`` always leaves an open set around it (the negative real axis
        is inside every sector), so only the real bounds and the sector range need checking.

        Raises
        ------
        RegionError
            Saying why the region is empty or not in the left half plane, and what to try.
        """
        for key in self.KEYS:
            value = getattr(self, key)
            if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value)):
                raise RegionError(f"pole region: {key} must be a finite number or None, got {value!r}")
        if self.re_max is None:
            raise RegionError(
                "pole region: re_max is required (the region must lie in the open left half "
                "plane, bounded away from the imaginary axis); try re_max=-0.5"
            )
        if self.re_max >= 0:
            raise RegionError(
                f"pole region: re_max={self.re_max:g} >= 0, but the region must lie in the open "
                "left half plane; try a negative re_max such as -0.5"
            )
        if self.re_min is not None and self.re_min >= self.re_max:
            raise RegionError(
                f"pole region is empty: re_min={self.re_min:g} >= re_max={self.re_max:g}; "
                "choose re_min < re_max"
            )
        if self.abs_max is not None:
            if self.abs_max <= 0:
                raise RegionError(
                    f"pole region is empty: abs_max={self.abs_max:g} <= 0; choose a positive "
                    "radius larger than |re_max|"
                )
            if self.abs_max <= abs(self.re_max):
                raise RegionError(
                    f"pole region is empty: abs_max={self.abs_max:g} <= |re_max|={abs(self.re_max):g}"
                    ", so no point of the disc |s| <= abs_max lies left of re_max; raise abs_max "
                    "or move re_max toward 0"
                )
            if self.re_min is not None and self.re_min <= -self.abs_max:
                pass  # re_min is redundant: the disc already bounds the real part
        if self.zeta_min is not None and not 0.0 <= self.zeta_min < 1.0:
            raise RegionError(
                f"pole region: zeta_min={self.zeta_min:g} is outside [0, 1); zeta_min >= 1 leaves "
                "only the negative real axis and < 0 admits unstable directions; try 0.5–0.8"
            )

    def _bounds(self, margin: float) -> tuple[float, float, float, float]:
        """(re_max, re_min, abs_max, zeta_min) shrunk by ``margin``; unset bounds are inf/0."""
        re_max = (self.re_max if self.re_max is not None else math.inf) - margin
        re_min = (self.re_min if self.re_min is not None else -math.inf) + margin
        abs_max = (self.abs_max if self.abs_max is not None else math.inf) - margin
        zeta = self.zeta_min if self.zeta_min is not None else -math.inf
        return re_max, re_min, abs_max, zeta

    def violation(self, poles: ArrayLike) -> np.ndarray:
        """Per-pole distance-like violation, 0 inside the region.

        The sum over the set bounds of ``max(0, x - re_max)``, ``max(0, re_min - x)``,
        ``max(0, |λ| - abs_max)`` and ``max(0, zeta_min |λ| + x)`` (the last is
        :math:`|\\lambda|(\\zeta_{min} - \\zeta)`); all in rad/s and continuous, so it serves as
        the optimisers' penalty.

        Parameters
        ----------
        poles : (k,) array_like of complex

        Returns
        -------
        numpy.ndarray
            ``(k,)`` nonnegative floats.
        """
        lam = np.asarray(poles, dtype=complex).ravel()
        x, r = lam.real, np.abs(lam)
        v = np.zeros(lam.shape)
        if self.re_max is not None:
            v += np.maximum(x - self.re_max, 0.0)
        if self.re_min is not None:
            v += np.maximum(self.re_min - x, 0.0)
        if self.abs_max is not None:
            v += np.maximum(r - self.abs_max, 0.0)
        if self.zeta_min is not None:
            v += np.maximum(self.zeta_min * r + x, 0.0)
        return v

    def contains(self, poles: ArrayLike, *, tol: float = 1e-9) -> bool:
        """True when every pole's :meth:`violation` is at most ``tol`` (True for no poles)."""
        v = self.violation(poles)
        return bool(v.size == 0 or np.max(v) <= tol)

    def to_dict(self) -> dict[str, float | None]:
        """The four bounds by key (``None`` when unset)."""
        return {k: getattr(self, k) for k in self.KEYS}

    def text(self) -> str:
        """The :meth:`parse` form, e.g. ``"re_max=-0.5,abs_max=20"``."""
        return ",".join(f"{k}={getattr(self, k):g}" for k in self.KEYS if getattr(self, k) is not None)

    # Interior helpers ---------------------------------------------------------------------
    def _scale(self) -> float:
        """A length scale of the region (rad/s)."""
        assert self.re_max is not None
        return abs(self.re_max)

    def _margin(self) -> float:
        """Margin by which the optimiser aims inside the region (1 % of its narrowest width)."""
        assert self.re_max is not None
        widths = [abs(self.re_max)]
        if self.re_min is not None:
            widths.append(self.re_max - self.re_min)
        if self.abs_max is not None:
            widths.append(self.abs_max - abs(self.re_max))
        return 0.01 * min(widths)

    def _real_interval(self, margin: float) -> tuple[float, float]:
        """``(lo, hi)`` of the real segment inside the shrunk region (``lo`` may be -inf)."""
        re_max, re_min, abs_max, _ = self._bounds(margin)
        return max(re_min, -abs_max), re_max

    def _targets(self, n: int) -> np.ndarray:
        """``n`` distinct real points well inside the region (pole-placement start)."""
        lo, hi = self._real_interval(self._margin())
        hi_in = hi - 0.05 * abs(hi)
        lo_in = max(lo + 0.05 * (hi - lo), 3.0 * hi_in) if math.isfinite(lo) else 3.0 * hi_in
        if n == 1:
            return np.array([0.5 * (hi_in + lo_in)])
        return np.linspace(hi_in, lo_in, n)


#: Default region for a sliding-surface design flown by a ~100 Hz controller: poles decay at
#: least as fast as exp(-0.5 t) (a 2 s time constant at worst) and are slower than 20 rad/s
#: (about 3 Hz), i.e. more than 30 times below the 628 rad/s sample rate, so the discrete-time
#: closed loop stays close to the continuous design and well clear of the actuator bandwidth.
DEFAULT_REGION = PoleRegion(re_max=-0.5, abs_max=20.0)
PoleRegion.DEFAULT = DEFAULT_REGION


# --------------------------------------------------------------------------------------------
# Robustness measures (§4.6.2)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobustnessMeasures:
    """The non-normality measures of thesis §4.6.2 for a closed loop :math:`A_c`.

    Attributes
    ----------
    Delta2, DeltaF : float
        :math:`\\Delta_{2,F} = \\|A_cA_c^T - A_c^TA_c\\|_{2,F}^{1/2} / \\|A_c\\|_{2,F}`; 0 when normal.
    K_W : float
        :math:`K(W) = \\|W\\|_2\\|W^{-1}\\|_2`, unit-norm eigenvectors; 1 when normal.
    MS : float
        Skewness :math:`\\|T\\|_2/\\|A_c\\|_2`, complex Schur :math:`A_c = S(D+T)S^*`; 0 when normal.
    delta : float
        :math:`\\|\\phi M_r - M_r\\phi\\|_2/\\|A_c\\|_2`, polar :math:`A_c = \\phi M_r`; 0 when normal.
    nu : float
        :math:`\\nu = n^{1/2}\\|Q_r^{-1}\\|_F`, unit-norm eigenvectors :math:`Q_r`. Its optimum is
        ``n`` (a unitary :math:`Q_r` has :math:`\\|Q_r^{-1}\\|_F = n^{1/2}`), which is 1 only for
        n = 1; the thesis's "ν = 1 when normal" holds for its 1x1 sub-system only. Always
        :math:`K(W) \\le \\nu \\le n K(W)`.
    """

    Delta2: float
    DeltaF: float
    K_W: float
    MS: float
    delta: float
    nu: float

    def to_dict(self) -> dict[str, float]:
        """The six measures by name."""
        return {
            "Delta2": self.Delta2,
            "DeltaF": self.DeltaF,
            "K_W": self.K_W,
            "MS": self.MS,
            "delta": self.delta,
            "nu": self.nu,
        }


def _square(Ac: ArrayLike, name: str = "Ac") -> np.ndarray:
    M = np.asarray(Ac)
    if M.ndim == 1 and M.size == 0:
        M = M.reshape(0, 0)
    if M.ndim == 0:
        M = M.reshape(1, 1)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise DesignError(f"{name}: expected a square matrix, got shape {M.shape}")
    if not np.iscomplexobj(M):
        M = M.astype(float)
    if not np.all(np.isfinite(M)):
        raise DesignError(f"{name}: expected finite entries, got {M}")
    return M


def _eigvec_frame(M: np.ndarray, T: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Unit-norm eigenvector matrix; the Schur vectors when ``M`` is numerically normal.

    For a normal matrix with repeated eigenvalues the eigenvectors are not unique and a general
    eigensolver may return a skewed basis; the Schur vectors are then an orthonormal eigenbasis.
    """
    off = np.linalg.norm(np.triu(T, 1))
    if off <= 1e3 * _EPS * max(np.linalg.norm(M), _EPS):
        return S
    _, W = np.linalg.eig(M)
    return W / np.linalg.norm(W, axis=0)


def robustness_measures(Ac: ArrayLike) -> RobustnessMeasures:
    """The six robustness measures of thesis §4.6.2.

    Parameters
    ----------
    Ac : (n, n) array_like
        Closed-loop matrix, e.g. :math:`A_q - B_q K_q C_q` (4.66).

    Returns
    -------
    RobustnessMeasures
        For ``Ac == 0`` (any size) and for 1x1 and empty matrices the optimal values
        ``(0, 0, 1, 0, 0, n)`` (``nu = 1`` for n <= 1).

    Notes
    -----
    For a defective (or numerically defective) matrix the eigenvector frame :math:`W` is
    (nearly) singular: ``K_W`` and ``nu`` are then large finite numbers (typically 1e8–1e17, as
    rounding decides), and both are ``inf`` when the computed :math:`W` is exactly singular. The
    function never raises for such matrices. Both are computed from the singular values
    :math:`s_i` of :math:`W`: :math:`K(W) = s_1/s_n`, :math:`\\nu = \\sqrt{n\\sum_i s_i^{-2}}`.

    Raises
    ------
    DesignError
        When ``Ac`` is not square or has non-finite entries.
    """
    M = _square(Ac)
    n = M.shape[0]
    if n == 0 or not np.any(M):
        return RobustnessMeasures(0.0, 0.0, 1.0, 0.0, 0.0, float(max(n, 1)))
    if n == 1:
        return RobustnessMeasures(0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
    MH = M.conj().T
    comm = M @ MH - MH @ M
    n2, nF = np.linalg.norm(M, 2), np.linalg.norm(M, "fro")
    Delta2 = math.sqrt(np.linalg.norm(comm, 2)) / n2
    DeltaF = math.sqrt(np.linalg.norm(comm, "fro")) / nF
    T, S = sla.schur(M.astype(complex), output="complex")
    MS = np.linalg.norm(np.triu(T, 1), 2) / n2
    phi, Mr = sla.polar(M, side="right")
    delta = np.linalg.norm(phi @ Mr - Mr @ phi, 2) / n2
    W = _eigvec_frame(M, T, S)
    s = np.linalg.svd(W, compute_uv=False)
    if s[-1] <= 0.0:
        K_W = nu = math.inf
    else:
        K_W = float(s[0] / s[-1])
        nu = float(math.sqrt(n * np.sum(s**-2.0)))
    return RobustnessMeasures(float(Delta2), float(DeltaF), K_W, float(MS), float(delta), nu)


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


def _pole_list(poles: np.ndarray) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in poles]


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class OutputFeedbackPlacement:
    """A static output-feedback gain placing the poles of :math:`A - BKC` robustly.

    Attributes
    ----------
    K : (m, p) numpy.ndarray
        The gain :math:`K_q` of (4.66).
    poles : (n,) numpy.ndarray of complex
        Eigenvalues of :math:`A - BKC`, sorted by real part then imaginary part.
    measures : RobustnessMeasures
        §4.6.2 measures of :math:`A - BKC`.
    method : str
        ``"normal_lyapunov"`` (Theorem 4.1 / eq. 4.73) or ``"eigvec_condition"``.
    region : PoleRegion
        The region the poles are inside.
    gain_norm : float
        :math:`\\|K\\|_F`.
    """

    K: np.ndarray
    poles: np.ndarray
    measures: RobustnessMeasures
    method: str
    region: PoleRegion
    gain_norm: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form; poles as ``[re, im]`` pairs."""
        return {
            "K": self.K.tolist(),
            "poles": _pole_list(self.poles),
            "measures": self.measures.to_dict(),
            "method": self.method,
            "region": self.region.to_dict(),
            "gain_norm": self.gain_norm,
        }


@dataclass(frozen=True, eq=False)
class StateFeedbackPlacement:
    """A state-feedback gain placing the poles of :math:`A - BK` robustly (App. C.3).

    Attributes
    ----------
    K : (m, n) numpy.ndarray
        The gain :math:`K_q` of (C.9).
    poles : (n,) numpy.ndarray of complex
        Eigenvalues of :math:`A - BK`.
    measures : RobustnessMeasures
        §4.6.2 measures of :math:`A - BK`.
    B1_residual_norm : float or None
        :math:`\\|B_1 - K B_2\\|_F` (C.14) when ``B1`` and ``B2`` were given.
    method : str
        ``"normal_lyapunov"`` or ``"eigvec_condition"``.
    region : PoleRegion
        The region the poles are inside.
    """

    K: np.ndarray
    poles: np.ndarray
    measures: RobustnessMeasures
    B1_residual_norm: float | None
    method: str = "eigvec_condition"
    region: PoleRegion = DEFAULT_REGION

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form; poles as ``[re, im]`` pairs."""
        return {
            "K": self.K.tolist(),
            "poles": _pole_list(self.poles),
            "measures": self.measures.to_dict(),
            "B1_residual_norm": self.B1_residual_norm,
            "method": self.method,
            "region": self.region.to_dict(),
        }


# --------------------------------------------------------------------------------------------
# The optimisation problem
# --------------------------------------------------------------------------------------------


class _Problem:
    """Data shared by both searches, Ac = A - B K C with K in R^{m x p}, and constants."""

    def __init__(
        self,
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        region: PoleRegion,
        gain_weight: float,
        alpha: float = 1.0,
        B1: np.ndarray | None = None,
        B2: np.ndarray | None = None,
        beta: float = 0.0,
    ) -> None:
        self.A, self.B, self.C, self.region = A, B, C, region
        self.n, self.m, self.p = A.shape[0], B.shape[1], C.shape[0]
        self.gain_weight, self.alpha = gain_weight, alpha
        self.use_b1 = B1 is not None and B2 is not None and beta > 0
        self.B1, self.B2, self.beta = B1, B2, beta
        self.margin = region._margin()
        self.w_pen = 1e3 / region._scale()
        self.bounds = region._bounds(self.margin)
        self.sa = math.sqrt(alpha)
        self.sg = math.sqrt(gain_weight)
        mp = self.m * self.p
        # Jacobian of extra() with respect to rs K (constant)
        rows = [self.sg * np.eye(mp)]
        if self.use_b1:
            assert B2 is not None
            rows.append(-math.sqrt(beta) * np.kron(np.eye(self.m), B2.T))
        self.J_extra = np.vstack(rows)

    def closed_loop(self, K: np.ndarray) -> np.ndarray:
        return self.A - self.B @ K @ self.C

    def extra(self, K: np.ndarray) -> np.ndarray:
        """Gain and B1 residuals shared by both searches."""
        if not self.use_b1:
            return self.sg * K.ravel()
        assert self.B1 is not None and self.B2 is not None
        return np.concatenate(
            [self.sg * K.ravel(), math.sqrt(self.beta) * (self.B1 - K @ self.B2).ravel()]
        )

    def penalty(self, lam: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        """Violations of the shrunk region times ``w``; gradients g with dv = Re(g dλ)."""
        re_max, re_min, abs_max, zeta = self.bounds
        x = lam.real
        v = np.zeros(lam.shape)
        g = np.zeros(lam.shape, dtype=complex)
        t = x - re_max
        v += np.maximum(t, 0.0)
        g += t > 0
        if re_min > -math.inf:
            t = re_min - x
            v += np.maximum(t, 0.0)
            g -= t > 0
        if abs_max < math.inf or zeta > -math.inf:
            r = np.abs(lam)
            unit = np.conj(lam) / np.maximum(r, 1e-300)
            if abs_max < math.inf:
                t = r - abs_max
                v += np.maximum(t, 0.0)
                g += np.where(t > 0, unit, 0.0)
            if zeta > -math.inf:
                z = min(zeta + 0.01, 0.999)
                t = z * r + x
                v += np.maximum(t, 0.0)
                g += np.where(t > 0, z * unit + 1.0, 0.0)
        return w * v, w * g

    def score(self, K: np.ndarray, meas: RobustnessMeasures) -> float:
        """Selection score: K_W, plus the weighted B1 residual when one is requested."""
        s = meas.K_W
        if self.use_b1:
            assert self.B1 is not None and self.B2 is not None
            s = self.alpha * s + self.beta * float(np.sum((self.B1 - K @ self.B2) ** 2))
        return s


def _eig(Ac: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues, unit eigenvectors X and Y = X^{-1} (pinv when X is singular)."""
    lam, X = np.linalg.eig(Ac)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        Y = np.linalg.pinv(X)
    return lam, X, Y


def _finite(r: np.ndarray, J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if not (np.isfinite(r).all() and np.isfinite(J).all()):
        r = np.nan_to_num(r, nan=_KAPPA_CAP, posinf=_KAPPA_CAP, neginf=-_KAPPA_CAP)
        J = np.nan_to_num(J, nan=0.0, posinf=0.0, neginf=0.0)
    return r, J


# Method 2: eigenvector conditioning --------------------------------------------------------


def _kappa_eval(prob: _Problem, theta: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
    """Residuals [sqrt(alpha)(kappa_i - 1); penalty; gain; B1] and their analytic Jacobian.

    With unit right eigenvectors X and Y = X^{-1}, kappa_i = ||Y[i, :]|| is the condition number
    of eigenvalue i and nu^2 = n sum kappa_i^2. For dA the eigen-perturbation is M = Y dA X,
    dλ_i = M_ii, dX = X Cm with Cm_ij = M_ij/(λ_j - λ_i) (i != j) and Cm_ii fixing ||x_i|| = 1;
    then dY = -Cm Y and dkappa_i = -Re(sum_j Cm_ij conj(Y_i)·Y_j)/kappa_i. For K[a, b],
    dA = -B[:, a] C[b, :] is rank one, M = -(YB)[:, a] (CX)[b, :], so every sum is a product
    of n x m and p x n matrices.
    """
    m, p = prob.m, prob.p
    K = theta.reshape(m, p)
    lam, X, Y = _eig(prob.closed_loop(K))
    kappa = np.linalg.norm(Y, axis=1)
    YB = Y @ prob.B  # (n, m)
    CX = prob.C @ X  # (p, n)
    diff = lam[None, :] - lam[:, None]  # [i, j] = λ_j - λ_i
    tiny = 1e-12 * max(1.0, float(np.max(np.abs(lam))))
    ok = np.abs(diff) > tiny
    D = np.where(ok, 1.0 / np.where(ok, diff, 1.0), 0.0)
    G = X.conj().T @ X
    H = Y.conj() @ Y.T
    # cii[a, b, i] = Re(((G * D^T) @ YB)[i, a] CX[b, i]);  S1[a, b, i] = -YB[i, a] (CX (D*H)^T)[b, i]
    GDY = (G * D.T) @ YB  # (n, m)
    CDH = CX @ (D * H).T  # (p, n)
    cii = np.real(GDY.T[:, None, :] * CX[None, :, :])
    S1 = -(YB.T[:, None, :] * CDH[None, :, :])
    dkappa = -(np.real(S1) + cii * np.real(np.diag(H))) / kappa
    dlam = -(YB.T[:, None, :] * CX[None, :, :])  # (m, p, n)
    r_pen, g = prob.penalty(lam, w)
    mp = m * p
    r = np.concatenate([prob.sa * (np.minimum(kappa, _KAPPA_CAP) - 1.0), r_pen, prob.extra(K)])
    J = np.vstack(
        [
            prob.sa * dkappa.reshape(mp, -1).T,
            np.real(g[:, None] * dlam.reshape(mp, -1).T),
            prob.J_extra,
        ]
    )
    return _finite(r, J)


# Method 1: Theorem 4.1 / eq. 4.73 ---------------------------------------------------------


class _LyapunovParam:
    """P = L L^T + eps I and Q = R R^T + eps I from the lower triangles of L and R."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.rows = np.tril_indices(n)
        self.size = n * (n + 1) // 2

    def unpack(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        L = np.zeros((self.n, self.n))
        R = np.zeros((self.n, self.n))
        L[self.rows] = theta[: self.size]
        R[self.rows] = theta[self.size :]
        return L, R

    def pack(self, L: np.ndarray, R: np.ndarray) -> np.ndarray:
        return np.concatenate([L[self.rows], R[self.rows]])

    def directions(self, L: np.ndarray) -> np.ndarray:
        """d(L L^T) for each lower-triangular entry L[i, j]: e_i l_j^T + l_j e_i^T, (N, n, n)."""
        i, j = self.rows
        E = np.zeros((self.size, self.n, self.n))
        E[np.arange(self.size), i, :] = L[:, j].T
        return E + E.transpose(0, 2, 1)


def _kron(X: np.ndarray, Z: np.ndarray) -> np.ndarray:
    """np.kron for 2-D arrays without its generic overhead."""
    return (X[:, None, :, None] * Z[None, :, None, :]).reshape(
        X.shape[0] * Z.shape[0], X.shape[1] * Z.shape[1]
    )


def _lyap_eval(
    prob: _Problem, par: _LyapunovParam, theta: np.ndarray, w: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residual of (4.73) normalised by ||Q||_F, penalty and extras, their Jacobian, and K.

    For P, Q the gain is K = Y(P)^† rsQ_q (4.74) with Y = P B ⊗ C^T + B ⊗ P C^T (4.67, P
    symmetric; ^† through the normal equations 4.71 with a 1e-12 relative ridge). The residual
    matrix is R = P Ac + Ac P + Q; (P, Q) -> (cP, cQ) leaves K and R/||Q||_F unchanged, so the
    normalised residual cannot be reduced by shrinking P and Q. Differentiating the normal
    equations gives (Y^T Y) dK = L*(E) + B^T dP R C^T + B^T R dP C^T with
    E = dQ + dP Ac + Ac dP and L*(E) = B^T P E C^T + B^T E P C^T; then dR = E - L(dK).
    """
    n, m, p = prob.n, prob.m, prob.p
    A, B, C = prob.A, prob.B, prob.C
    L, Rf = par.unpack(theta)
    eye = np.eye(n)
    P = L @ L.T + 1e-8 * eye
    Q = Rf @ Rf.T + 1e-8 * eye
    PB, PCt = P @ B, P @ C.T
    Y = _kron(PB, C.T) + _kron(B, PCt)
    G = Y.T @ Y
    G[np.diag_indices_from(G)] += 1e-12 * np.trace(G) + 1e-300
    Yp = np.linalg.solve(G, Y.T)
    k = Yp @ (Q + P @ A + A @ P).ravel()
    K = k.reshape(m, p)
    Ac = A - B @ K @ C
    Rres = P @ Ac + Ac @ P + Q
    s = np.linalg.norm(Q)
    N = par.size
    t = 2 * N
    dP = np.zeros((t, n, n))
    dQ = np.zeros((t, n, n))
    dP[:N] = par.directions(L)
    dQ[N:] = par.directions(Rf)
    E = dQ + dP @ Ac + Ac @ dP
    F = B.T @ dP @ (Rres @ C.T) + (B.T @ Rres) @ dP @ C.T
    dk = E.reshape(t, -1) @ Yp.T + F.reshape(t, -1) @ (Yp @ Yp.T)
    dK = dk.reshape(t, m, p)
    dR = E - PB @ dK @ C - B @ dK @ PCt.T
    ds = (dQ.reshape(t, -1) @ Q.ravel()) / s
    r1 = prob.sa * Rres.ravel() / s
    J1 = prob.sa * (dR.reshape(t, -1).T / s - np.outer(Rres.ravel(), ds) / s**2)
    lam, X, Yv = _eig(Ac)
    dlam = -np.sum((Yv @ B) @ dK * (C @ X).T[None], axis=2)
    r_pen, g = prob.penalty(lam, w)
    r = np.concatenate([r1, r_pen, prob.extra(K)])
    J = np.vstack([J1, np.real(g[:, None] * dlam.T), prob.J_extra @ dk.T])
    r, J = _finite(r, J)
    return r, J, K


# Driver -----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Candidate:
    K: np.ndarray
    method: str
    poles: np.ndarray
    max_violation: float
    measures: RobustnessMeasures | None = None


def _candidate(prob: _Problem, K: np.ndarray, method: str) -> _Candidate:
    poles = _sorted_poles(np.linalg.eigvals(prob.closed_loop(K)))
    v = prob.region.violation(poles)
    vmax = float(np.max(v)) if v.size else 0.0
    meas = robustness_measures(prob.closed_loop(K)) if vmax == 0.0 else None
    return _Candidate(K, method, poles, vmax, meas)


def _sorted_poles(poles: np.ndarray) -> np.ndarray:
    poles = np.asarray(poles, dtype=complex)
    return poles[np.lexsort((poles.imag, poles.real))]


#: Penalty continuation: the region penalty weight rises through these fractions of its final
#: value (1000 / |re_max|), one short Levenberg–Marquardt run each. A stiff hinge penalty from the
#: start makes LM zig-zag along the region boundary; the continuation converges in a few dozen
#: evaluations instead of hundreds.
_PENALTY_STAGES = (1e-3, 1e-2, 1e-1, 1.0)


def _levenberg_marquardt(
    f: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], x: np.ndarray, nfev: int
) -> np.ndarray:
    """Minimise ||r(x)||^2 by the damped Gauss–Newton iteration (C.3) of Appendix C.1.

    :math:`x^{i+1} = x^i - [J^TJ + \\lambda_i \\,\\mathrm{diag}(J^TJ)]^{-1}J^T r` (Marquardt's
    scaled form of C.3 with :math:`\\omega_i = 1`): a step is kept only when it lowers the
    cost, :math:`\\lambda_i` shrinks after a success and grows tenfold after a failure. At most
    ``nfev`` evaluations of ``f``, which returns the residual and its Jacobian.
    """
    r, J = f(x)
    cost = float(r @ r)
    lam = 1e-3
    for _ in range(nfev - 1):
        g = J.T @ r
        H = J.T @ J
        d = np.diag(H).copy()
        d = np.maximum(d, 1e-12 * max(float(d.max()), 1e-300))
        try:
            step = -np.linalg.solve(H + lam * np.diag(d), g)
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        x_new = x + step
        r_new, J_new = f(x_new)
        cost_new = float(r_new @ r_new)
        if cost_new < cost:
            small = cost - cost_new <= 1e-12 * cost or float(step @ step) <= 1e-24 * (
                1.0 + float(x @ x)
            )
            x, r, J, cost = x_new, r_new, J_new, cost_new
            lam = max(lam / 3.0, 1e-9)
            if small:
                break
        else:
            lam *= 10.0
            if lam > 1e12:
                break
    return x


def _minimise(
    prob: _Problem,
    f: Callable[[np.ndarray, float], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    nfev: int,
    stages: tuple[float, ...] = _PENALTY_STAGES,
) -> np.ndarray:
    """Levenberg–Marquardt with penalty continuation over ``stages``."""
    x = x0
    for s in stages:
        w = s * prob.w_pen
        x = _levenberg_marquardt(lambda th, w=w: f(th, w), x, nfev)
    return x


def _charpoly_residual(
    prob: _Problem, targets: np.ndarray
) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Residual det(sI - A + BKC) - prod(s - targets), coefficients scaled by powers of |target|.

    The Jacobian is by forward differences (only m p columns).
    """
    n, m, p = prob.n, prob.m, prob.p
    s = float(np.max(np.abs(targets)))
    sc = s ** np.arange(1, n + 1)
    want = np.real(np.poly(targets))[1:] / sc

    def res(th: np.ndarray) -> np.ndarray:
        lam = np.linalg.eigvals(prob.closed_loop(th.reshape(m, p)))
        return np.real(np.poly(lam))[1:] / sc - want

    def f(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = res(th)
        h = 1e-7 * (1.0 + np.abs(th))
        J = np.column_stack([(res(th + h[i] * e) - r) / h[i] for i, e in enumerate(np.eye(th.size))])
        return r, J

    return f


def _pole_placement_starts(prob: _Problem) -> list[np.ndarray]:
    """Gains from scipy's robust pole placement (Tits–Yang) when the problem reduces to one.

    rank C = n: K C ranges over all m x n gains, so place (A, B) and map back with C^+;
    rank B = n: the dual (A^T, C^T) is placed instead.
    """
    n = prob.n
    targets = prob.region._targets(n)
    starts = []
    rank_b = np.linalg.matrix_rank(prob.B)
    rank_c = np.linalg.matrix_rank(prob.C)
    try:
        if rank_c == n and rank_b == prob.m:
            Ks = place_poles(prob.A, prob.B, targets, method="YT").gain_matrix
            starts.append(Ks @ np.linalg.pinv(prob.C))
        if rank_b == n and rank_c == prob.p:
            G = place_poles(prob.A.T, prob.C.T, targets, method="YT").gain_matrix
            starts.append(np.linalg.pinv(prob.B) @ G.T)
    except (ValueError, np.linalg.LinAlgError):
        pass
    return starts


def _exact_normal(prob: _Problem) -> np.ndarray | None:
    """K making A - B K C the nearest symmetric matrix with spectrum in the region, if reachable.

    Needs rank B = rank C = n, so that B K C ranges over all n x n matrices. The target is
    sym(A) with its eigenvalues clipped into the region's real segment: symmetric, hence normal
    (K_W = 1), and the exact solution of (4.64) with P = I, Q = -2 A_c.
    """
    n = prob.n
    if np.linalg.matrix_rank(prob.B) < n or np.linalg.matrix_rank(prob.C) < n:
        return None
    lo, hi = prob.region._real_interval(prob.margin)
    w, V = np.linalg.eigh(0.5 * (prob.A + prob.A.T))
    T = (V * np.clip(w, lo, hi)) @ V.T
    T = 0.5 * (T + T.T)
    return np.linalg.pinv(prob.B) @ (prob.A - T) @ np.linalg.pinv(prob.C)


def _search(
    prob: _Problem, *, seed: int, max_iter: int, time_budget_s: float, n_starts: int
) -> list[_Candidate]:
    """Run both searches; return every candidate (deterministic for a seed within budget).

    Method 1 runs from its starts with ``max_iter // 4`` evaluations per penalty stage. Method 2
    explores every start with ``max_iter // 6`` per stage, then polishes the two most promising
    results (fewest violations, then smallest cost) with ``max_iter`` more at the final weight.
    """
    t0 = time.perf_counter()
    n, m, p = prob.n, prob.m, prob.p
    rng = np.random.default_rng(seed)
    cands: list[_Candidate] = []

    def over_budget() -> bool:
        return time.perf_counter() - t0 > time_budget_s

    def done() -> bool:
        feas = [c.measures.K_W for c in cands if c.measures is not None]
        return bool(feas and min(feas) <= 1.0 + 1e-10 and not prob.use_b1) or over_budget()

    K_exact = _exact_normal(prob)
    if K_exact is not None:
        cands.append(_candidate(prob, K_exact, "normal_lyapunov"))
        if done():
            return cands

    # Method 1: Theorem 4.1, LM on (4.73) over P = LL^T + eps I, Q = RR^T + eps I
    par = _LyapunovParam(n)
    sigma = -float(prob.region._targets(1)[0])  # P = I, Q = 2 sigma I aims at Ac = -sigma I

    def lyap(th: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        return _lyap_eval(prob, par, th, w)[:2]

    lyap_starts = [par.pack(np.eye(n), math.sqrt(2 * sigma) * np.eye(n))]
    for _ in range(max(n_starts - 1, 0)):
        L0 = np.eye(n) + 0.3 * np.tril(rng.normal(size=(n, n)))
        R0 = math.sqrt(2 * sigma) * (np.eye(n) + 0.3 * np.tril(rng.normal(size=(n, n))))
        lyap_starts.append(par.pack(L0, R0))
    lyap_cands: list[_Candidate] = []
    for x0 in lyap_starts:
        x = _minimise(prob, lyap, x0, max(5, max_iter // 4))
        K = _lyap_eval(prob, par, x, prob.w_pen)[2]
        lyap_cands.append(_candidate(prob, K, "normal_lyapunov"))
        if over_budget():
            break
    cands += lyap_cands
    if done():
        return cands

    # Method 2: eigenvector conditioning over K; explore then polish
    def kappa(th: np.ndarray, w: float) -> tuple[np.ndarray, np.ndarray]:
        return _kappa_eval(prob, th, w)

    scale = (1.0 + np.linalg.norm(prob.A, 2)) / max(
        np.linalg.norm(prob.B, 2) * np.linalg.norm(prob.C, 2), _EPS
    )
    starts = ([K_exact] if K_exact is not None else []) + _pole_placement_starts(prob)
    starts += [np.zeros((m, p))] + [c.K for c in lyap_cands]
    starts += [scale * rng.normal(size=(m, p)) / math.sqrt(m * p) for _ in range(n_starts)]
    explored: list[tuple[bool, float, int, np.ndarray]] = []
    for i, K0 in enumerate(starts):
        x = _minimise(prob, kappa, K0.ravel(), max(5, max_iter // 6))
        r = kappa(x, prob.w_pen)[0]
        explored.append((bool(np.any(r[n : 2 * n] > 0)), float(np.sum(r**2)), i, x))
        if over_budget():
            break
    explored.sort(key=lambda e: e[:3])
    if all(e[0] for e in explored):
        # rescue: no start reached the region; assign the characteristic polynomial of
        # in-region target poles (a smooth, well-posed system when p + m - 1 >= n), then polish
        lo, hi = prob.region._real_interval(prob.margin)
        mag = float(np.mean(np.abs(np.linalg.eigvals(prob.A)))) + abs(hi)
        for k in range(4 * max(n_starts, 1)):
            if over_budget():
                break
            targets = prob.region._targets(n)
            if k % 2:  # random conjugate pairs left of re_max, clipped into the region below
                re = hi - 0.05 * abs(hi) - rng.uniform(0.0, 2.0 * mag, size=n // 2)
                im = rng.uniform(0.0, 2.0 * mag, size=n // 2)
                targets = np.concatenate([re + 1j * im, re - 1j * im, targets[: n % 2]])
            K0 = scale * rng.normal(size=(m, p)) / math.sqrt(m * p)
            x = _levenberg_marquardt(_charpoly_residual(prob, targets), K0.ravel(), max_iter // 2)
            r = kappa(x, prob.w_pen)[0]
            if not np.any(r[n : 2 * n] > 0):
                explored.insert(0, (False, float(np.sum(r**2)), -1, x))
                break
    for *_, x0 in explored[:2]:
        x = _minimise(prob, kappa, x0, max_iter // 2, stages=(1.0, 30.0))
        cands.append(_candidate(prob, x.reshape(m, p), "eigvec_condition"))
        if done():
            break
    return cands


def _better(a: _Candidate, b: _Candidate) -> bool:
    if a.measures is not None and b.measures is not None:
        return a.measures.K_W < b.measures.K_W
    if a.measures is not None or b.measures is not None:
        return a.measures is not None
    return a.max_violation < b.max_violation


def _choose(prob: _Problem, cands: list[_Candidate], what: str) -> _Candidate:
    feasible = [c for c in cands if c.measures is not None]
    if feasible:
        return min(feasible, key=lambda c: prob.score(c.K, c.measures))  # type: ignore[arg-type]
    best = min(cands, key=lambda c: c.max_violation)
    n, m, p = prob.n, prob.m, prob.p
    poles = format_complex(best.poles)
    raise RegionError(
        f"no {what} put all {n} poles of the closed loop inside the region "
        f"{prob.region.text()!r}: the best max violation found is {best.max_violation:.4g} rad/s "
        f"with poles [{poles}]; widen the region (move re_max toward 0, lower re_min, raise "
        f"abs_max, lower zeta_min) or use a compensator — the working triple may not satisfy "
        f"Kimura–Davison p+m-1>=n (here p+m-1 = {p + m - 1}, n = {n})"
    )


def _matrices(
    A: ArrayLike, B: ArrayLike, C: ArrayLike | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    def mat(v: ArrayLike, name: str) -> np.ndarray:
        M = np.array(v, dtype=float)
        if M.ndim == 0:
            M = M.reshape(1, 1)
        if M.ndim == 1 and M.size == 0:
            M = M.reshape(0, 0)
        if M.ndim != 2:
            raise DesignError(f"{name}: expected a 2-D matrix, got an array of {M.ndim} dimension(s)")
        if not np.all(np.isfinite(M)):
            raise DesignError(f"{name}: expected finite entries")
        return M

    Am = mat(A, "A")
    n = Am.shape[0]
    if Am.shape != (n, n):
        raise DesignError(f"A: expected a square matrix, got {Am.shape[0]}x{Am.shape[1]}")
    Bm = mat(B, "B")
    if Bm.size == 0 and n == 0:
        Bm = Bm.reshape(0, Bm.shape[1] if Bm.ndim == 2 else 0)
    if Bm.shape[0] != n:
        raise DesignError(f"B: expected {n} rows to match A ({n}x{n}), got {Bm.shape[0]}")
    Cm = np.eye(n) if C is None else mat(C, "C")
    if Cm.shape[1] != n:
        raise DesignError(f"C: expected {n} columns to match A ({n}x{n}), got {Cm.shape[1]}")
    return Am, Bm, Cm


def _check_options(**opts: float) -> None:
    for name, value in opts.items():
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise DesignError(f"{name}: expected a finite number >= 0, got {value!r}")


def place_output_feedback(
    A: ArrayLike,
    B: ArrayLike,
    C: ArrayLike,
    region: PoleRegion,
    *,
    seed: int = 0,
    gain_weight: float = 1e-4,
    max_iter: int = 40,
    time_budget_s: float = 5.0,
    n_starts: int = 2,
) -> OutputFeedbackPlacement:
    """Robust static output feedback: poles of :math:`A - BKC` in ``region``, nearly normal.

    Runs the Theorem 4.1 search (``normal_lyapunov``: Levenberg–Marquardt over :math:`P, Q` on
    the residual (4.73), :math:`K = Y(P)^\\dagger rsQ_q(P, Q)` (4.74)) and the direct
    eigenvector-conditioning search (``eigvec_condition``), each from several starts, and keeps
    the gain with the smallest :math:`K(W)` among those with every pole inside the region.

    Starts: for method 1, :math:`P = I, Q = 2\\sigma I` (closed-loop target :math:`-\\sigma I`
    in the region) and ``n_starts - 1`` seeded perturbations; for method 2, a Tits–Yang
    pole-placement gain when rank C = n (state feedback in disguise) or rank B = n (its dual),
    zero, the best method-1 gain and ``n_starts`` seeded random gains. When rank B = rank C = n
    any closed loop is reachable and the nearest symmetric matrix with spectrum in the region
    is assigned exactly (:math:`K(W) = 1`). If no start reaches the region, up to
    ``4 * n_starts`` seeded characteristic-polynomial assignments (in-region targets) are tried
    as rescue starts before :class:`RegionError` is raised.

    Parameters
    ----------
    A : (n, n) array_like
        :math:`A_q` of the working triple, e.g. :math:`\\tilde A_{11}` (§4.6.1).
    B : (n, m) array_like
        :math:`B_q`, e.g. :math:`\\tilde B_1`.
    C : (p, n) array_like
        :math:`C_q`, e.g. :math:`\\tilde C_1`.
    region : PoleRegion
        Where the closed-loop poles must lie; validated first.
    seed : int
        Seed of the random starts; the result is a deterministic function of the inputs and
        ``seed`` unless the time budget cuts the search short.
    gain_weight : float
        Weight of ``||K||_F**2`` in the eigvec_condition and normal_lyapunov costs (keeps gains
        moderate; the cost of normality is O(1)).
    max_iter : int
        Residual evaluations allowed per Levenberg–Marquardt run.
    time_budget_s : float
        Wall-clock guard: once exceeded, remaining starts are skipped (then the result may
        depend on machine speed). Normal searches finish far inside the default.
    n_starts : int
        Number of seeded random starts per method.

    Returns
    -------
    OutputFeedbackPlacement
        For an empty working triple (n = 0) an empty (m, p) gain, no poles, optimal measures.

    Raises
    ------
    RegionError
        When the region is invalid, or when no gain found puts every pole inside it (the
        message gives the best max violation, the poles reached and what to try).
    DesignError
        On inconsistent shapes or bad options.
    """
    region.validate()
    Am, Bm, Cm = _matrices(A, B, C)
    _check_options(gain_weight=gain_weight, max_iter=max_iter, time_budget_s=time_budget_s)
    n, m, p = Am.shape[0], Bm.shape[1], Cm.shape[0]
    if n == 0:
        return OutputFeedbackPlacement(
            _frozen(np.zeros((m, p))), _frozen(np.zeros(0, complex)), robustness_measures(Am),
            "normal_lyapunov", region, 0.0,
        )
    prob = _Problem(Am, Bm, Cm, region, float(gain_weight))
    cands = _search(prob, seed=seed, max_iter=int(max_iter), time_budget_s=time_budget_s,
                    n_starts=int(n_starts))
    best = _choose(prob, cands, f"static output-feedback gain K ({m}x{p})")
    assert best.measures is not None
    return OutputFeedbackPlacement(
        _frozen(best.K), _frozen(best.poles), best.measures, best.method, region,
        float(np.linalg.norm(best.K)),
    )


def place_state_feedback(
    A: ArrayLike,
    B: ArrayLike,
    region: PoleRegion,
    *,
    B1: ArrayLike | None = None,
    B2: ArrayLike | None = None,
    alpha: float = 1.0,
    beta: float = 1.0,
    seed: int = 0,
    gain_weight: float = 1e-4,
    max_iter: int = 40,
    time_budget_s: float = 5.0,
    n_starts: int = 2,
) -> StateFeedbackPlacement:
    """Robust multi-objective state feedback, thesis Appendix C.3 (eq. C.9–C.16).

    :math:`A_c = A - BK` (C.9) with every pole in ``region`` and as nearly normal as possible
    (J1: the Theorem 4.1 residual (C.13) in the ``normal_lyapunov`` search, the eigenvalue
    condition numbers in the ``eigvec_condition`` search), and optionally
    :math:`\\|\\mathcal B_1\\| = \\|B_1 - K B_2\\|` (C.14, J2 of C.15) small: the cost is
    :math:`J = \\alpha J_1 + \\beta J_2` (C.16). Used by the observer-based design (Chapter 6)
    for :math:`K_s` and for choosing the uncertainty distribution matrix.

    Parameters
    ----------
    A : (n, n) array_like
    B : (n, m) array_like
    region : PoleRegion
    B1 : (m, r) array_like, optional
    B2 : (n, r) array_like, optional
        Both or neither; with them the selection score is
        ``alpha * K_W + beta * ||B1 - K B2||_F**2`` instead of ``K_W``.
    alpha, beta : float
        Weights of J1 and J2 (C.16); ``beta`` is ignored without ``B1``/``B2``.
    seed, gain_weight, max_iter, time_budget_s, n_starts
        As for :func:`place_output_feedback`.

    Returns
    -------
    StateFeedbackPlacement

    Raises
    ------
    RegionError
        Invalid region, or no gain found puts every pole inside it.
    DesignError
        On inconsistent shapes or bad options.
    """
    region.validate()
    Am, Bm, _ = _matrices(A, B, None)
    _check_options(alpha=alpha, beta=beta, gain_weight=gain_weight, max_iter=max_iter,
                   time_budget_s=time_budget_s)
    n, m = Am.shape[0], Bm.shape[1]
    if (B1 is None) != (B2 is None):
        raise DesignError("B1 and B2: give both (the residual B1 - K B2 of C.14) or neither")
    B1m = B2m = None
    if B1 is not None and B2 is not None:
        B1m, B2m = np.atleast_2d(np.array(B1, float)), np.atleast_2d(np.array(B2, float))
        if B2m.shape[0] != n or B1m.shape != (m, B2m.shape[1]):
            raise DesignError(
                f"B1, B2: expected B2 of shape ({n}, r) and B1 of shape ({m}, r), got "
                f"B1 {B1m.shape} and B2 {B2m.shape}"
            )
    if n == 0:
        K = _frozen(np.zeros((m, 0)))
        res = None if B1m is None else float(np.linalg.norm(B1m))
        return StateFeedbackPlacement(K, _frozen(np.zeros(0, complex)), robustness_measures(Am),
                                      res, "normal_lyapunov", region)
    prob = _Problem(Am, Bm, np.eye(n), region, float(gain_weight), float(alpha), B1m, B2m,
                    float(beta) if B1m is not None else 0.0)
    cands = _search(prob, seed=seed, max_iter=int(max_iter), time_budget_s=time_budget_s,
                    n_starts=int(n_starts))
    best = _choose(prob, cands, f"state-feedback gain K ({m}x{n})")
    assert best.measures is not None
    res = None if B1m is None or B2m is None else float(np.linalg.norm(B1m - best.K @ B2m))
    return StateFeedbackPlacement(_frozen(best.K), _frozen(best.poles), best.measures, res,
                                  best.method, region)
