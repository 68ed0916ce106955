"""The pictures of a campaign summary: envelope maps and Monte Carlo spreads, drawn with matplotlib.

- :func:`envelope_png`: one cell per flight point on the speed x altitude plane, coloured by a
  controller's worst case there (the colour scale shared by every controller, so that two maps
  compare), its value printed in the cell; grey for a point where a run diverged or failed.
- :func:`montecarlo_png`: per flight point, the spread of a metric over the draws, one box (median,
  quartiles, 5-95 % whiskers) and the runs as dots per controller side by side; diverged runs are
  counted above the plot.

The figures are drawn by matplotlib's non-interactive Agg canvas (no pyplot, no display, no global
backend switch) and written as 8-bit RGB PNGs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..formatting import series_colour
from ..record import png_bytes
from ..safe_io import atomic_write

__all__ = ["ENVELOPE_SIZE_PX", "MONTECARLO_SIZE_PX", "envelope_png", "montecarlo_png"]

#: Size of an envelope picture (width, height) [px].
ENVELOPE_SIZE_PX = (640, 420)
#: Size of a Monte Carlo picture (width, height) [px].
MONTECARLO_SIZE_PX = (900, 480)
_DPI = 100
#: Colour of a cell with no finite value (a run diverged or failed there).
_NO_VALUE = "#969696"
_SPEED_LABEL = {"mach": "Mach", "vc_kts": "calibrated airspeed [kt]", "vt_fps": "true airspeed [ft/s]"}


def _figure(size_px: tuple[int, int]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size_px[0] / _DPI, size_px[1] / _DPI), dpi=_DPI)
    FigureCanvasAgg(fig)
    return fig


def _save_png(fig: Any, path: str | Path) -> Path:
    """Render ``fig`` on its Agg canvas and write it as an 8-bit RGB PNG (atomically)."""
    fig.canvas.draw()
    return atomic_write(path, png_bytes(np.asarray(fig.canvas.buffer_rgba())[..., :3]), "PNG")


def _text(v: float) -> str:
    if math.isnan(v):
        return "failed"
    return "inf" if math.isinf(v) else f"{v:.3g}"


def envelope_png(path: str | Path, cells: Sequence[tuple[Any, float]], lo: float, hi: float, *, title: str,
                 label: str) -> Path:
    """Write the envelope map of one controller and one metric.

    Parameters
    ----------
    cells : sequence of (FlightPoint, value)
        The worst value at each flight point (``inf``: a run diverged; ``nan``: no run flew).
    lo, hi : float
        The colour scale (shared by the controllers compared).
    title, label : str
        Picture title; the metric's name and unit on the colour bar.
    """
    from matplotlib import colormaps
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.patches import Rectangle

    fig = _figure(ENVELOPE_SIZE_PX)
    ax = fig.add_subplot()
    norm, cmap = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0), colormaps["viridis"]
    xs = sorted({fp.speed for fp, _ in cells})
    ys = sorted({fp.alt_ft / 1000.0 for fp, _ in cells})
    dx = 0.8 * min((b - a for a, b in zip(xs, xs[1:], strict=False)), default=0.1 * (xs[0] or 1.0))
    dy = 0.8 * min((b - a for a, b in zip(ys, ys[1:], strict=False)), default=0.1 * (ys[0] or 1.0))
    for fp, v in cells:
        x, y = fp.speed, fp.alt_ft / 1000.0
        colour = cmap(norm(v)) if math.isfinite(v) else _NO_VALUE
        ax.add_patch(Rectangle((x - dx / 2, y - dy / 2), dx, dy, facecolor=colour, edgecolor="black", lw=0.5))
        r, g, b = colour[:3] if math.isfinite(v) else (0.6, 0.6, 0.6)
        ink = "black" if 0.3 * r + 0.59 * g + 0.11 * b > 0.5 else "white"
        ax.text(x, y, _text(v), ha="center", va="center", color=ink, fontsize=9)
    ax.set_xlim(xs[0] - dx, xs[-1] + dx)
    ax.set_ylim(ys[0] - dy, ys[-1] + dy)
    ax.set_xticks(xs)
    ax.set_yticks(ys)
    speed_key = cells[0][0].speed_key if cells else "mach"
    ax.set_xlabel(_SPEED_LABEL.get(speed_key, speed_key))
    ax.set_ylabel("altitude [kft]")
    ax.set_title(title, fontsize=10)
    fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, label=label)
    fig.tight_layout()
    return _save_png(fig, path)


def montecarlo_png(path: str | Path, values: Mapping[str, Mapping[str, Sequence[float]]], *, title: str,
                   label: str, zero_line: bool = False) -> Path:
    """Write the Monte Carlo spread of one metric: per flight point, one box and the runs per controller (or per
    pair of controllers, for paired differences), with the number of runs under each box.

    Parameters
    ----------
    values : mapping
        ``{flight point: {controller: [value per run]}}``; ``inf`` marks a diverged run (counted above
        the plot, not drawn).
    title, label : str
        Picture title; the metric's name and unit on the y axis.
    zero_line : bool
        Draw y = 0 (a difference's even line).
    """

    fig = _figure(MONTECARLO_SIZE_PX)
    ax = fig.add_subplot()
    points = list(values)
    ctrls = list(dict.fromkeys(c for p in points for c in values[p]))
    def colours(j: int) -> tuple[float, ...]:  # the recording's colours (formatting.SERIES_COLOURS)
        return tuple(c / 255.0 for c in series_colour(j))

    width = 0.8 / max(1, len(ctrls))
    rng = np.random.default_rng(0)  # the dots' horizontal jitter only
    labelled: set[str] = set()
    for j, c in enumerate(ctrls):
        for i, p in enumerate(points):
            v = np.asarray(values[p].get(c, []), dtype=float)
            finite = v[np.isfinite(v)]
            x = i - 0.4 + width * (j + 0.5)
            if finite.size:
                ax.boxplot([finite], positions=[x], widths=0.7 * width, whis=(5, 95), showfliers=False,
                           patch_artist=True, manage_ticks=False,
                           boxprops={"facecolor": colours(j), "alpha": 0.35}, medianprops={"color": colours(j)})
                ax.plot(x + rng.uniform(-0.25, 0.25, finite.size) * width, finite, ".", color=colours(j), ms=3,
                        label=None if c in labelled else c)
                labelled.add(c)
            if v.size:
                ax.annotate(f"n={finite.size}", (x, 0.0), xycoords=("data", "axes fraction"), xytext=(0, 3),
                            textcoords="offset points", ha="center", va="bottom", fontsize=9, color=colours(j))
            if finite.size < v.size:
                ax.annotate(f"{v.size - finite.size} diverged", (x, 1.0), xycoords=("data", "axes fraction"),
                            ha="center", va="bottom", fontsize=8, color=colours(j))
    if zero_line:
        ax.axhline(0.0, color="#444444", linewidth=1.0)
    ax.set_xticks(range(len(points)))
    ax.set_xticklabels(points, fontsize=10)
    ax.tick_params(axis="y", labelsize=10)
    ax.set_xlim(-0.6, len(points) - 0.4)
    ax.set_ylabel(label)
    ax.set_title(title, fontsize=10, pad=14)
    ax.grid(axis="y", alpha=0.3)
    if labelled:
        ax.legend(loc="upper right", fontsize=9, markerscale=3)
    fig.tight_layout()
    return _save_png(fig, path)
