"""Regions of the complex plane for closed-loop poles (thesis §4.8, step 2 of the design procedure).

:class:`PoleRegion` is the "range of eigenvalues" the user supplies; it parses and checks itself,
measures how far poles lie outside it (the optimisers' penalty) and gives the shrunk region every
design aims at (:meth:`PoleRegion.shrunk`, the one shrink rule).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ..errors import RegionError

__all__ = ["DEFAULT_REGION", "PoleRegion"]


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

    def __post_init__(self) -> None:
        self.validate()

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

    # Shrinking and interior points -----------------------------------------------------------
    def shrunk(self, margin: float, *, relative: bool = False) -> PoleRegion:
        """The region pulled inside by ``margin``: the one shrink rule of the designs.

        Absolute (default): each set bound moves ``margin`` rad/s inwards (re_max - margin,
        re_min + margin, abs_max - margin) and zeta_min rises by 0.01. Relative: ``margin`` is a
        fraction f and the bounds scale, re_max (1 + f), re_min (1 - f), abs_max (1 - f),
        zeta_min (1 + f). zeta_min stays at most 0.999 in both. Unset bounds stay unset.

        The designs aim inside by different amounts (the robust optimiser by
        :meth:`interior_margin`, the observer's gain placement by 1 % of |re_max|, the compensator's
        polish by 1 % relative); each keeps its own margin so that no design moves.

        Parameters
        ----------
        margin : float
            rad/s (absolute) or a fraction (``relative=True``), >= 0.
        relative : bool

        Returns
        -------
        PoleRegion
        """
        def scaled(value: float | None, factor: float) -> float | None:
            return None if value is None else value * factor

        def moved(value: float | None, step: float) -> float | None:
            return None if value is None else value + step

        zeta = self.zeta_min
        if relative:
            up, down = 1.0 + margin, 1.0 - margin
            return PoleRegion(re_max=scaled(self.re_max, up), re_min=scaled(self.re_min, down),
                              abs_max=scaled(self.abs_max, down),
                              zeta_min=None if zeta is None else min(zeta * up, 0.999))
        return PoleRegion(re_max=moved(self.re_max, -margin), re_min=moved(self.re_min, margin),
                          abs_max=moved(self.abs_max, -margin),
                          zeta_min=None if zeta is None else min(zeta + 0.01, 0.999))

    def bounds(self) -> tuple[float, float, float, float]:
        """(re_max, re_min, abs_max, zeta_min) as numbers: unset bounds are +inf, -inf, +inf, -inf."""
        return (self.re_max if self.re_max is not None else math.inf,
                self.re_min if self.re_min is not None else -math.inf,
                self.abs_max if self.abs_max is not None else math.inf,
                self.zeta_min if self.zeta_min is not None else -math.inf)

    def length_scale(self) -> float:
        """A length scale of the region (rad/s): |re_max|."""
        assert self.re_max is not None
        return abs(self.re_max)

    def interior_margin(self) -> float:
        """Margin by which the robust optimiser aims inside the region (1 % of its narrowest width)."""
        assert self.re_max is not None
        widths = [abs(self.re_max)]
        if self.re_min is not None:
            widths.append(self.re_max - self.re_min)
        if self.abs_max is not None:
            widths.append(self.abs_max - abs(self.re_max))
        return 0.01 * min(widths)

    def real_interval(self, margin: float) -> tuple[float, float]:
        """``(lo, hi)`` of the real segment inside the region shrunk by ``margin`` (``lo`` may be -inf)."""
        re_max, re_min, abs_max, _ = self.shrunk(margin).bounds()
        return max(re_min, -abs_max), re_max

    def targets(self, n: int) -> np.ndarray:
        """``n`` distinct real points well inside the region (pole-placement start)."""
        lo, hi = self.real_interval(self.interior_margin())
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
