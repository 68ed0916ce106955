"""Text of complex numbers (poles, zeros) for messages, reports and tables: one formatter."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

__all__ = ["SERIES_COLOURS", "series_colour", "format_complex"]

#: One colour per series (controller) wherever several are drawn, the campaign's PNGs and its recording alike:
#: matplotlib's ``tab10`` as RGB 0-255, so the first controller is blue in both.
SERIES_COLOURS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                  (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))


def series_colour(i: int) -> tuple[int, int, int]:
    """The ``i``-th series' colour (:data:`SERIES_COLOURS`, cycling)."""
    return SERIES_COLOURS[i % len(SERIES_COLOURS)]


def format_complex(values: complex | Iterable[complex], digits: int = 4, *, pairs: bool = False,
                   empty: str = "none") -> str:
    """Comma-separated text of complex numbers: real ones as ``a``, the others as ``a+bj``.

    Parameters
    ----------
    values : complex or iterable of complex
        Eigenvalues, zeros, poles.
    digits : int
        Significant digits of each part (``g`` format).
    pairs : bool
        Sort by real part and write each conjugate pair once, as ``a±bj`` (pole lists); otherwise
        the values keep their order.
    empty : str
        The text of an empty list.
    """
    vals = [complex(z) for z in np.atleast_1d(np.asarray(values, dtype=complex)).ravel()]
    if pairs:
        vals.sort(key=lambda z: (z.real, -abs(z.imag)))
    out: list[str] = []
    used: set[int] = set()
    for i, z in enumerate(vals):
        if i in used:
            continue
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            out.append(f"{z.real:.{digits}g}")
            continue
        if pairs:
            mate = next((j for j in range(i + 1, len(vals))
                         if j not in used and abs(vals[j] - z.conjugate()) < 1e-6 * max(1.0, abs(z))), None)
            if mate is not None:
                used.add(mate)
                out.append(f"{z.real:.{digits}g}±{abs(z.imag):.{digits}g}j")
                continue
        out.append(f"{z.real:.{digits}g}{z.imag:+.{digits}g}j")
    return ", ".join(out) if out else empty
