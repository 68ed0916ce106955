"""The loop page of a recording: what the design's sampled loop looks like broken at the plant input.

One picture per design, drawn with matplotlib's Agg canvas (no display): the Bode magnitude and phase of each
loop-at-a-time transfer L_i(e^{jωT}) (input i broken, the others closed, :meth:`SampledLoop.broken_at_input
<flightsmc.sampled.SampledLoop.broken_at_input>`) and the largest singular value of the all-inputs loop; their
Nichols chart with the MIL-F-9490D box (±6 dB, ±45° about the critical point) and the disk margins the design's
requirement table reports; and the sampled closed loop's poles against the unit circle and the circle of the least
decay rate the design is held to.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .formatting import series_colour
from .sampled import SampledLoop, design_loop

__all__ = ["LOOP_PAGE_SIZE_PX", "loop_responses", "loop_page"]

#: Size of the picture (width, height) [px].
LOOP_PAGE_SIZE_PX = (1400, 1100)
_DPI = 100
_N_OMEGA = 400


def loop_responses(loop: SampledLoop, omega: np.ndarray) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """(L_i(e^{jωT}) per input name, σ̄ of the all-inputs loop L(e^{jωT})) on ``omega`` [rad/s]."""
    z = np.exp(1j * omega / loop.hz)

    def response(channel: int | None) -> np.ndarray:
        A, B, C = loop.broken_at_input(channel)
        X = np.linalg.solve(z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (z.size, *B.shape)))
        return C @ X  # (k, m_broken, m_broken)

    names = loop.inputs or tuple(f"u{i}" for i in range(loop.Gamma.shape[1]))
    per = {name: response(i)[:, 0, 0] for i, name in enumerate(names)}
    return per, np.linalg.svd(response(None), compute_uv=False)[:, 0]


def _margin_rows(rows: Sequence[Mapping[str, Any]]) -> dict[str, tuple[float, float]]:
    """{input or "all inputs at once": (gain margin [dB], phase margin [deg])} of a requirement table."""
    found: dict[str, dict[str, float]] = {}
    for row in rows:
        name = str(row.get("requirement", ""))
        for kind in ("gain margin", "phase margin"):
            if name.endswith(": " + kind) and isinstance(row.get("value"), (int, float)):
                found.setdefault(name[: -len(kind) - 2], {})[kind] = float(row["value"])
    return {k: (v.get("gain margin", math.nan), v.get("phase margin", math.nan)) for k, v in found.items()}


def loop_page(design: Any, hz: float, *, title: str = "") -> np.ndarray:
    """The loop page of ``design`` flown at ``hz`` as an (H, W, 3) uint8 RGB image (module notes)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    loop = design_loop(design, hz)
    nyquist = math.pi * hz
    omega = np.geomspace(1e-2, 0.999 * nyquist, _N_OMEGA)
    per, sigma = loop_responses(loop, omega)
    margins = _margin_rows(design.info.get("requirements") or [])
    fig = Figure(figsize=(LOOP_PAGE_SIZE_PX[0] / _DPI, LOOP_PAGE_SIZE_PX[1] / _DPI), dpi=_DPI, facecolor="#1e1e1e")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, hspace=0.22, wspace=0.22, left=0.06, right=0.98, top=0.93, bottom=0.06)
    left = grid[:, 0].subgridspec(2, 1, hspace=0.06)
    mag, phase = fig.add_subplot(left[0]), fig.add_subplot(left[1])
    nichols, poles = fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
    for ax in (mag, phase, nichols, poles):
        ax.set_facecolor("#262626")
        ax.tick_params(colors="#dddddd", labelsize=10)
        ax.grid(True, color="#444444", linewidth=0.6)
        for side in ax.spines.values():
            side.set_color("#777777")
    for i, (name, L) in enumerate(per.items()):
        colour = np.asarray(series_colour(i)) / 255.0
        g_db, ph = 20.0 * np.log10(np.maximum(np.abs(L), 1e-300)), np.degrees(np.unwrap(np.angle(L)))
        gm, pm = margins.get(name, (math.nan, math.nan))
        label = f"{name} (broken alone): disk {gm:.3g} dB / {pm:.3g} deg"
        mag.semilogx(omega, g_db, color=colour, linewidth=1.6, label=label)
        phase.semilogx(omega, ph, color=colour, linewidth=1.6)
        # Nichols: the phase shifted by whole turns so that the crossing of 0 dB lies in (-360, 0].
        k = int(np.argmin(np.abs(g_db)))
        shift = 360.0 * math.floor(-ph[k] / 360.0) if np.isfinite(ph[k]) else 0.0
        nichols.plot(ph + shift, g_db, color=colour, linewidth=1.6, label=name)
    gm, pm = margins.get("all inputs at once", (math.nan, math.nan))
    mag.semilogx(omega, 20.0 * np.log10(np.maximum(sigma, 1e-300)), color="#eeeeee", linewidth=1.0, linestyle="--",
                 label=f"all inputs: largest singular value, disk {gm:.3g} dB / {pm:.3g} deg")
    mag.axhline(0.0, color="#ff6060", linewidth=0.8)
    mag.set_ylabel("gain [dB]", color="#dddddd", fontsize=11)
    mag.tick_params(labelbottom=False)
    mag.legend(fontsize=9, loc="lower left", facecolor="#2e2e2e", labelcolor="#eeeeee", edgecolor="#555555")
    phase.set_ylabel("phase [deg]", color="#dddddd", fontsize=11)
    phase.set_xlabel(f"frequency [rad/s] (Nyquist {nyquist:.3g})", color="#dddddd", fontsize=11)
    for ax in (mag, phase):
        ax.set_xlim(omega[0], omega[-1])
    box = np.array([[-225.0, -6.0], [-135.0, -6.0], [-135.0, 6.0], [-225.0, 6.0], [-225.0, -6.0]])
    nichols.fill(box[:, 0], box[:, 1], color="#ff6060", alpha=0.25, label="6 dB / 45 deg about the critical point")
    nichols.plot([-180.0], [0.0], marker="+", color="#ff6060", markersize=12)
    nichols.set_xlim(-360.0, 0.0)
    nichols.set_ylim(-40.0, 40.0)
    nichols.set_xlabel("phase [deg]", color="#dddddd", fontsize=11)
    nichols.set_ylabel("gain [dB]", color="#dddddd", fontsize=11)
    nichols.set_title("Nichols, loop at a time: keep out of the red box", color="#eeeeee", fontsize=11)
    nichols.legend(fontsize=9, loc="upper left", facecolor="#2e2e2e", labelcolor="#eeeeee", edgecolor="#555555")
    lam = np.linalg.eigvals(loop.matrix())
    # Zoomed on z = 1, where a loop sampled fast has its poles, wide enough for the farthest one.
    span = max(float(np.max(np.abs(lam - 1.0))) * 1.25 if lam.size else 1.0, 1e-3)
    arc = np.exp(1j * np.linspace(-math.pi, math.pi, 20001))
    stated = (design.info.get("requirements_stated") or {}).get("decay_rate")
    decay = stated if isinstance(stated, (int, float)) else (design.info.get("sampled") or {}).get("min_decay")
    poles.plot(arc.real, arc.imag, color="#aaaaaa", linewidth=1.0, label="unit circle")
    if isinstance(decay, (int, float)) and decay > 0:
        r = math.exp(-float(decay) / hz)
        poles.plot(r * arc.real, r * arc.imag, color="#ff6060", linewidth=0.8, linestyle="--",
                   label=f"least decay {float(decay):.3g} 1/s")
    poles.plot(lam.real, lam.imag, "x", color="#6ab4ff", markersize=7, label=f"closed loop at {hz:g} Hz")
    rho = float(np.max(np.abs(lam))) if lam.size else 0.0
    poles.set_title(f"closed-loop poles (z), radius {rho:.6f}", color="#eeeeee", fontsize=11)
    poles.set_aspect("equal")
    poles.set_xlim(1.0 - span, 1.0 + 0.35 * span)
    poles.set_ylim(-0.675 * span, 0.675 * span)
    poles.legend(fontsize=9, loc="lower left", facecolor="#2e2e2e", labelcolor="#eeeeee", edgecolor="#555555")
    fig.suptitle(title or f"{design.method} design: the loop broken at the plant input", color="#eeeeee",
                 fontsize=13)
    fig.canvas.draw()
    return np.ascontiguousarray(np.asarray(fig.canvas.buffer_rgba())[..., :3])
