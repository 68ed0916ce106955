"""Robustness margins at the plant input of the sampled loop: disk margins and the actuator-effectiveness range.

Both are read on the loop a design flies (:class:`~flightsmc.sampled.SampledLoop`: the plant held over T,
the law linearised in its boundary layer as the runner steps it), so they include the zero-order hold's delay.

- **Disk margins** (balanced, skew 0; Seiler, Packard & Gahinet, "An introduction to disk margins", IEEE
  Control Systems 2020), with :func:`control.disk_margins` on the discrete loop transfer L = -K(z)P(z)
  broken at the plant input. python-control evaluates a discrete system at z = exp(jωT), ω in rad/s, so the
  grid runs from 1e-3 rad/s to the Nyquist rate π/T (it warns above it); it holds the angular frequencies
  of the loop's eigenvalues, and is refined around the smallest disk. *Loop-at-a-time*: one input broken,
  the others closed (a SISO disk); *simultaneous*: independent perturbations at all inputs at once (the μ
  upper bound of python-control, which needs slycot). Gain margin [dB] = 20 log₁₀ γ_max, phase margin [deg]
  of the disk. A loop that fails its requirement has no margin: 0 dB, 0°.
- **Effectiveness range**: the factors κ on the applied input (u_applied = κ u, unknown to the controller)
  for which the sampled loop still meets its requirement (:class:`~flightsmc.sampled.SampledRequirement`):
  the connected interval around κ = 1 of a common factor on B, and of each input's own factor with the
  others at 1. A scan outward from 1 then bisection; searched within :data:`EFFECTIVENESS_CAP`, and a bound
  equal to the cap means "at least this far" (an unstable island between scan points could be missed).

MIL-F-9490D asks for 6 dB gain and 45° phase margin of a flight-control loop; :data:`EFFECTIVENESS_REQUIRED` is
the per-actuator effectiveness range asked of these designs (0.5–1.5).

- **Entry perturbations** of A and B (relative, structured): the first-order sensitivity of the closed-loop
  poles (:func:`elementwise_sensitivity`), the margin it gives (:func:`elementwise_margin`) and the exact
  spectral abscissa in the first-order worst directions (:func:`worst_direction_abscissa`), on the
  continuous-time linearised loop; the observer design ranks its candidates by the last.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .sampled import SampledLoop, SampledRequirement, design_loop, requirement_for, sampled_loop
from .triple import DesignTriple

__all__ = [
    "rms_shortfalls",
    "elementwise_margin",
    "elementwise_sensitivity",
    "worst_direction_abscissa",
    "EFFECTIVENESS_CAP",
    "EFFECTIVENESS_REQUIRED",
    "MIL_GAIN_DB",
    "MIL_PHASE_DEG",
    "DiskMargin",
    "Margins",
    "disk_margins",
    "effectiveness_range",
    "NO_MARGIN",
    "loop_margins",
    "margins_of",
    "design_margins",
    "unmet",
]

#: Range searched for the effectiveness factors.
EFFECTIVENESS_CAP = (0.0, 10.0)
#: The per-actuator effectiveness range a design must tolerate.
EFFECTIVENESS_REQUIRED = (0.5, 1.5)
#: MIL-F-9490D gain and phase margins.
MIL_GAIN_DB = 6.0
MIL_PHASE_DEG = 45.0
#: Lowest frequency of the disk-margin grid [rad/s] and the grid sizes.
_OMEGA_MIN = 1e-3
_N_COARSE = 120
_N_FINE = 25
#: Relative width at which the effectiveness bisection stops.
_BISECT_RTOL = 1e-6


@dataclass(frozen=True)
class DiskMargin:
    """A balanced disk margin: the gain range [10^(-g/20), 10^(g/20)] and ±phase the loop tolerates together.

    Attributes
    ----------
    gain_db : float
        Disk-based gain margin [dB] (inf: no finite bound).
    phase_deg : float
        Disk-based phase margin [deg].
    alpha : float
        The disk size α (python-control's DM): 1/max_ω μ(S - I/2).
    frequency_rad_s : float
        Where the disk is smallest.
    """

    gain_db: float
    phase_deg: float
    alpha: float
    frequency_rad_s: float

    def to_dict(self) -> dict[str, float]:
        return {"gain_db": float(self.gain_db), "phase_deg": float(self.phase_deg)}


NO_MARGIN = DiskMargin(gain_db=0.0, phase_deg=0.0, alpha=0.0, frequency_rad_s=math.nan)


def _grid(loop: SampledLoop) -> np.ndarray:
    """Log grid from 1e-3 rad/s to just below Nyquist π/T, with the angular frequencies of the loop's eigenvalues."""
    nyquist = math.pi * loop.hz * (1.0 - 1e-9)
    lam = np.linalg.eigvals(loop.matrix())
    own = np.abs(np.angle(lam[lam != 0])) * loop.hz
    own = own[(own > _OMEGA_MIN) & (own < nyquist)]
    return np.unique(np.concatenate([np.geomspace(_OMEGA_MIN, nyquist, _N_COARSE), own, [nyquist]]))


def _worst_disk(L: Any, omega: np.ndarray, nyquist: float) -> DiskMargin:
    """Smallest disk of L (a discrete :class:`control.StateSpace`) over ``omega``, refined on a finer grid
    between the neighbours of the worst point."""
    import control  # here, not at import: python-control takes about a second to import

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        DM, DGM, DPM = control.disk_margins(L, omega, returnall=True)
        k = int(np.argmin(DM))
        lo, hi = omega[max(k - 1, 0)], omega[min(k + 1, omega.size - 1)]
        fine = np.geomspace(lo, min(hi, nyquist), _N_FINE)
        DMf, DGMf, DPMf = control.disk_margins(L, fine, returnall=True)
    j = int(np.argmin(DMf))
    if DMf[j] < DM[k]:
        return DiskMargin(float(DGMf[j]), float(DPMf[j]), float(DMf[j]), float(fine[j]))
    return DiskMargin(float(DGM[k]), float(DPM[k]), float(DM[k]), float(omega[k]))


def disk_margins(loop: SampledLoop, *, simultaneous: bool = True) -> tuple[dict[str, DiskMargin], DiskMargin | None]:
    """Balanced disk margins of a (nominally stable) sampled loop at the plant input.

    Returns
    -------
    loop_at_a_time : dict of str to DiskMargin
        Per input (one broken, the others closed).
    simultaneous : DiskMargin or None
        All inputs at once (``None`` when not asked for).
    """
    import control

    omega = _grid(loop)
    nyquist = float(omega[-1])
    T = loop.period
    names = loop.inputs or tuple(f"u{i}" for i in range(loop.Gamma.shape[1]))
    per = {}
    for i, name in enumerate(names):
        A_L, B_L, C_L = loop.broken_at_input(i)
        per[name] = _worst_disk(control.ss(A_L, B_L, C_L, np.zeros((1, 1)), dt=T), omega, nyquist)
    both = None
    if simultaneous:
        A_L, B_L, C_L = loop.broken_at_input(None)
        m = B_L.shape[1]
        both = _worst_disk(control.ss(A_L, B_L, C_L, np.zeros((m, m)), dt=T), omega, nyquist)
    return per, both


def _edge(ok: Any, start: float, stop: float, *, n: int) -> float:
    """The last factor from ``start`` toward ``stop`` (scanned, then bisected) at which ``ok`` holds, ``stop``
    itself when it holds all the way (the caller knows ok(start))."""
    if stop > 0:
        scan = np.geomspace(start, stop, n + 1)[1:]
    else:  # toward 0: geometric down to start/1000, then 0 itself
        scan = np.append(np.geomspace(start, 1e-3 * start, n)[1:], stop)
    good = start
    for kappa in scan:
        if not ok(kappa):
            bad = kappa
            break
        good = kappa
    else:
        return float(stop)
    while abs(bad - good) > _BISECT_RTOL * max(abs(good), 1e-12):
        mid = 0.5 * (good + bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
    return float(good)


def effectiveness_range(loop: SampledLoop, requirement: SampledRequirement, *,
                        cap: tuple[float, float] = EFFECTIVENESS_CAP) -> tuple[tuple[float, float],
                                                                               dict[str, tuple[float, float]]]:
    """The common and per-input effectiveness ranges [lo, hi] ∋ 1 for which the loop meets ``requirement``.

    ``(nan, nan)`` when the nominal loop (κ = 1) does not meet it.
    """
    m = loop.Gamma.shape[1]
    names = loop.inputs or tuple(f"u{i}" for i in range(m))

    def interval(scale: Any) -> tuple[float, float]:
        def ok(kappa: float) -> bool:
            return requirement.meets(loop.spectral_radius(scale(kappa)))

        if not ok(1.0):
            return (math.nan, math.nan)
        return (_edge(ok, 1.0, cap[0], n=24), _edge(ok, 1.0, cap[1], n=24))

    common = interval(lambda kappa: kappa)
    per = {}
    for i, name in enumerate(names):
        def one(kappa: float, i: int = i) -> np.ndarray:
            k = np.ones(m)
            k[i] = kappa
            return k

        per[name] = interval(one)
    return common, per


@dataclass(frozen=True)
class Margins:
    """Margins of one sampled loop (:func:`loop_margins`).

    Attributes
    ----------
    hz : float
    spectral_radius : float
    meets_requirement : bool
    loop_at_a_time : dict of str to DiskMargin
    simultaneous : DiskMargin or None
    common : (float, float)
        Effectiveness range of a common factor on B.
    per_input : dict of str to (float, float)
    cap : (float, float)
        The search range of the effectiveness factors.
    """

    hz: float
    spectral_radius: float
    meets_requirement: bool
    loop_at_a_time: Mapping[str, DiskMargin]
    simultaneous: DiskMargin | None
    common: tuple[float, float]
    per_input: Mapping[str, tuple[float, float]]
    cap: tuple[float, float] = EFFECTIVENESS_CAP

    def robustness(self) -> dict[str, Any]:
        """The ``disk_margin`` and ``effectiveness_range`` entries of ``robustness`` in design.json."""
        return {
            "disk_margin": {
                "loop_at_a_time": {k: v.to_dict() for k, v in self.loop_at_a_time.items()},
                "simultaneous": (self.simultaneous or NO_MARGIN).to_dict(),
            },
            "effectiveness_range": {
                "common": [float(v) for v in self.common],
                "per_input": {k: [float(a) for a in v] for k, v in self.per_input.items()},
                "cap": [float(v) for v in self.cap],
            },
        }


def margins_of(loop: SampledLoop, requirement: SampledRequirement, *, simultaneous: bool = True,
               effectiveness: bool = True) -> Margins:
    """Disk margins and effectiveness ranges of a sampled loop (no margin when it fails ``requirement``)."""
    rho = loop.spectral_radius()
    ok = requirement.meets(rho)
    names = loop.inputs or tuple(f"u{i}" for i in range(loop.Gamma.shape[1]))
    if ok:
        per, both = disk_margins(loop, simultaneous=simultaneous)
    else:
        per, both = {k: NO_MARGIN for k in names}, NO_MARGIN if simultaneous else None
    nan2 = (math.nan, math.nan)
    if effectiveness:
        common, per_input = effectiveness_range(loop, requirement)
    else:
        common, per_input = nan2, {k: nan2 for k in names}
    return Margins(hz=loop.hz, spectral_radius=rho, meets_requirement=ok, loop_at_a_time=per, simultaneous=both,
                   common=common, per_input=per_input)


def loop_margins(plant: DesignTriple, law: Any, hz: float, *, requirement: SampledRequirement | None = None,
                 simultaneous: bool = True, effectiveness: bool = True) -> Margins:
    """Margins of a (plant, law) pair at ``hz``: the helper for design searches.

    Parameters
    ----------
    plant : DesignTriple
    law : ControlLaw
        Any runtime law (``design.law()``), linearised generically (:func:`~flightsmc.sampled.linearise_law`).
    hz : float
        Controller rate.
    requirement : SampledRequirement, optional
        Default ρ ≤ exp(-σ_min T) with the default σ_min at ``hz``.
    simultaneous, effectiveness : bool
        Skip the μ-based simultaneous disk margin or the effectiveness bisections (the costly parts).
    """
    req = requirement or SampledRequirement(hz=hz)
    return margins_of(sampled_loop(plant, law, hz), req, simultaneous=simultaneous, effectiveness=effectiveness)


def design_margins(design: Any, hz: float, *, loop: SampledLoop | None = None) -> Margins:
    """Margins of a design's loop at ``hz``, held to the design's requirement
    (:func:`~flightsmc.sampled.requirement_for`)."""
    loop = design_loop(design, hz) if loop is None else loop
    return margins_of(loop, requirement_for(design, hz))


def requirement_table(robustness: Mapping[str, Any], *, gain_db: float = MIL_GAIN_DB,
                      phase_deg: float = MIL_PHASE_DEG,
                      effectiveness: tuple[float, float] = EFFECTIVENESS_REQUIRED) -> list[dict[str, Any]]:
    """Each hard requirement on a design's loop at the plant input, its figure and whether it is met.

    Disk margins of ``gain_db`` / ``phase_deg`` (MIL-F-9490D's 6 dB / 45° by default) for each input's loop and
    for all inputs at once, and per input the ``effectiveness`` range (:data:`EFFECTIVENESS_REQUIRED` by default)
    the loop must stay stable over. One row per requirement: ``requirement`` (what), ``value`` (the design's
    figure), ``bound``, ``unit``, ``met``, ``text`` (the shortfall in words, for a row not met). Empty where the
    robustness has no margins (a design not yet verified at a rate).
    """
    rows: list[dict[str, Any]] = []
    dm = robustness.get("disk_margin") or {}
    loops: Sequence[tuple[str, Mapping[str, float]]] = [*(dm.get("loop_at_a_time") or {}).items()]
    if dm.get("simultaneous"):
        loops = [*loops, ("all inputs at once", dm["simultaneous"])]
    for name, mg in loops:
        gm, pm = float(mg["gain_db"]), float(mg["phase_deg"])
        rows.append({"requirement": f"{name}: gain margin", "value": gm, "bound": gain_db, "unit": "dB",
                     "met": bool(gm >= gain_db), "text": f"{name}: gain margin {gm:.3g} dB < {gain_db:g} dB"})
        rows.append({"requirement": f"{name}: phase margin", "value": pm, "bound": phase_deg, "unit": "deg",
                     "met": bool(pm >= phase_deg), "text": f"{name}: phase margin {pm:.3g} deg < {phase_deg:g} deg"})
    lo_req, hi_req = effectiveness
    for name, (lo, hi) in ((robustness.get("effectiveness_range") or {}).get("per_input") or {}).items():
        rows.append({"requirement": f"{name}: effectiveness range", "value": [float(lo), float(hi)],
                     "bound": [lo_req, hi_req], "unit": "", "met": bool(lo <= lo_req and hi >= hi_req),
                     "text": f"{name}: effectiveness range [{lo:.3g}, {hi:.3g}] does not hold "
                             f"[{lo_req:g}, {hi_req:g}]"})
    return rows


def unmet(robustness: Mapping[str, Any]) -> list[str]:
    """What of MIL-F-9490D's 6 dB / 45° (each loop, and all at once) and the 0.5–1.5 per-actuator
    effectiveness a design's ``robustness`` does not meet, one phrase each (:func:`requirement_table`)."""
    return [row["text"] for row in requirement_table(robustness) if not row["met"]]


def rms_shortfalls(info: Mapping[str, Any]) -> list[str]:
    """The outputs whose RMS the flight tuning predicts above its acceptable RMS (``info["flight_tuning"]``:
    ``predicted.rms.outputs`` against ``predicted.scales.outputs``, the ``output_scale`` stated or its default),
    one phrase each; empty for a design without flight tuning. A prediction of the linear sampled loop in the
    tuning's turbulence, reported beside the hard requirements (:func:`unmet`), not refused: the flight is the
    verdict."""
    predicted = (info.get("flight_tuning") or {}).get("predicted") or {}
    rms = (predicted.get("rms") or {}).get("outputs") or {}
    acceptable = (predicted.get("scales") or {}).get("outputs") or {}
    turbulence = predicted.get("turbulence", "its")
    out = []
    for name, value in rms.items():
        bound = acceptable.get(name)
        if isinstance(bound, (int, float)) and math.isfinite(bound) and value > bound:
            out.append(f"{name}: predicted RMS {value:.3g} in {turbulence} turbulence > acceptable {bound:.3g}")
    return out


def elementwise_sensitivity(A: np.ndarray, B: np.ndarray, Acl: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """First-order sensitivity of the closed-loop poles to relative perturbations of A and B.

    With every entry of A and B scaled by (1 + ε_ij), |ε_ij| <= f, a simple closed-loop pole λ_k
    moves by dλ_k = Σ ε_ij A_ij a_i b_j + Σ ε_ij B_ij a_i c_j to first order, with a the plant part
    of its left eigenvector (y_kᴴ x_k = 1), b the plant part of its right eigenvector and c the
    control it produces (u = U z). So Re λ_k can grow by at most f σ_k with
    σ_k = Σ |A_ij| |Re a_i b_j| + Σ |B_ij| |Re a_i c_j|.

    Parameters
    ----------
    A, B : ndarray
        Plant matrices.
    Acl : (n + n_c, n + n_c) ndarray
        Closed loop whose first n states are the plant's: Acl[:n] = [A + B U_x, B U_c].
    n : int

    Returns
    -------
    re, sigma : ndarray
        Re λ_k and σ_k for every closed-loop pole.
    """
    lam, X = np.linalg.eig(Acl)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return lam.real, np.full(lam.size, math.inf)
    BU = Acl[:n] - np.hstack([A, np.zeros((n, Acl.shape[0] - n))])
    U = np.linalg.lstsq(B, BU, rcond=None)[0]
    sigma = np.empty(lam.size)
    for k in range(lam.size):
        a, b, c = Y[k, :n], X[:n, k], U @ X[:, k]
        sigma[k] = (np.sum(np.abs(A) * np.abs(np.real(np.outer(a, b))))
                    + np.sum(np.abs(B) * np.abs(np.real(np.outer(a, c)))))
    return lam.real, sigma


def elementwise_margin(A: np.ndarray, B: np.ndarray, Acl: np.ndarray, n: int) -> float:
    """The relative entry perturbation f of A and B that the closed loop survives to first order:
    min_k (-Re λ_k)/σ_k (:func:`elementwise_sensitivity`)."""
    re, sigma = elementwise_sensitivity(A, B, Acl, n)
    with np.errstate(divide="ignore"):
        return float(np.min(np.where(sigma > 0, -re / sigma, math.inf)))


def worst_direction_abscissa(A: np.ndarray, B: np.ndarray, loop: Any, n: int, f: float) -> float:
    """Largest closed-loop real part over the first-order worst-case entry perturbations of size f.

    For each closed-loop pole λ_k (one of each conjugate pair) the plant is perturbed in the
    direction that increases Re λ_k most to first order (:func:`elementwise_sensitivity`):
    ΔA_ij = f sign(A_ij Re a_i b_j) A_ij, ΔB_ij = f sign(B_ij Re a_i c_j) B_ij, and the perturbed
    loop's spectral abscissa is computed exactly. ``loop(A_p, B_p)`` returns the closed loop with
    the plant replaced. A negative value means stable under all these structured perturbations.
    """
    Acl = loop(A, B)
    lam, X = np.linalg.eig(Acl)
    try:
        Y = np.linalg.inv(X)
    except np.linalg.LinAlgError:
        return math.inf
    BU = Acl[:n] - np.hstack([A, np.zeros((n, Acl.shape[0] - n))])
    U = np.linalg.lstsq(B, BU, rcond=None)[0]
    worst = -math.inf
    for k in range(lam.size):
        if lam[k].imag < -1e-9:
            continue
        a, b, c = Y[k, :n], X[:n, k], U @ X[:, k]
        dA = f * np.sign(A * np.real(np.outer(a, b))) * A
        dB = f * np.sign(B * np.real(np.outer(a, c))) * B
        worst = max(worst, float(np.max(np.linalg.eigvals(loop(A + dA, B + dB)).real)))
    return worst
