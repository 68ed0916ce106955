"""Which limit clipped each input: the bookkeeping both flight runners share.

Each controller step the runner rate-limits the demand d about the previous command, then applies
the position limits: ``cmd = min(max(d, u_prev - R T, lo), u_prev + R T, hi)``. An input is

- **position-limited** at a step when its demand lies outside [lo, hi] (``clip(d, lo, hi) != d``);
- **rate-limited** when the rate limit kept the command from the position-clipped demand
  (``cmd != clip(d, lo, hi)``).

Both can hold at once (a demand beyond the stop while the command still slews toward it). The
fractions are over the controller steps flown, and the events quote the limits in deviation
coordinates about trim, as the recordings plot the inputs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from operator import add, sub

import numpy as np

__all__ = ["LimitLog", "classify_limits", "limited_command", "EVENT_MERGE_S"]

#: A limit that lets go for less than this [s] and clips again gets no new event.
EVENT_MERGE_S = 0.5


def classify_limits(demand: np.ndarray, cmd: np.ndarray, lo: np.ndarray, hi: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(position_limited, rate_limited) boolean arrays of the shape of ``demand`` (steps × inputs)."""
    pclip = np.minimum(np.maximum(demand, lo), hi)
    return pclip != demand, cmd != pclip


def limited_command(demand: list[float], previous: list[float], max_move: list[float], lo: list[float],
                    hi: list[float]) -> list[float]:
    """The command a runner applies for ``demand``: rate-limited about the ``previous`` command (at most
    ``max_move`` per period), then position-limited: min(max(d, p - s, lo), p + s, hi), on plain lists (the
    loops step floats)."""
    return list(map(min, map(max, demand, map(sub, previous, max_move), lo), map(add, previous, max_move), hi))


@dataclass(frozen=True)
class LimitLog:
    """Per-step limit flags of a run and what follows from them.

    Attributes
    ----------
    t : (K,) ndarray
        Times of the controller steps flown [s].
    position, rate : (K, m) bool ndarrays
        Position- and rate-limited flags per step and input.
    demand : (K, m) ndarray
        The demand in deviation from trim (NaN where it was not kept: only clipped steps are needed).
    inputs : tuple of str
    lo, hi : (m,) ndarray
        Position limits in deviation from trim.
    rate_per_s : (m,) ndarray
        Rate limits [1/s].
    """

    t: np.ndarray
    position: np.ndarray
    rate: np.ndarray
    demand: np.ndarray
    inputs: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    rate_per_s: np.ndarray

    @classmethod
    def from_sparse(cls, n_steps: int, T: float, clipped: Sequence[tuple[int, int, bool, bool, float]],
                    inputs: Sequence[str], lo: np.ndarray, hi: np.ndarray, rate_per_s: np.ndarray) -> LimitLog:
        """From the runner's list of ``(step, input index, position?, rate?, demand deviation)`` of the
        clipped steps only (``n_steps`` steps flown, period ``T``)."""
        m = len(inputs)
        pos = np.zeros((n_steps, m), dtype=bool)
        rate = np.zeros((n_steps, m), dtype=bool)
        dem = np.full((n_steps, m), np.nan)
        for k, i, p, r, d in clipped:
            pos[k, i], rate[k, i], dem[k, i] = p, r, d
        return cls(t=np.arange(n_steps) * T, position=pos, rate=rate, demand=dem, inputs=tuple(inputs),
                   lo=np.asarray(lo, float), hi=np.asarray(hi, float), rate_per_s=np.asarray(rate_per_s, float))

    @property
    def any(self) -> np.ndarray:
        """(K, m): clipped by either limit."""
        return self.position | self.rate

    def fractions(self) -> dict[str, dict[str, float]]:
        """``{input: {"position_limited_fraction", "rate_limited_fraction"}}`` over the steps flown."""
        k = max(1, self.t.size)
        return {name: {"position_limited_fraction": float(np.count_nonzero(self.position[:, i])) / k,
                       "rate_limited_fraction": float(np.count_nonzero(self.rate[:, i])) / k}
                for i, name in enumerate(self.inputs)}

    def saturation_fraction(self) -> float:
        """Share of the steps with any input clipped by any limit."""
        return float(np.count_nonzero(self.any.any(axis=1))) / max(1, self.t.size)

    def intervals(self, t_end: float) -> tuple[tuple[str, float, float], ...]:
        """(input, start, end) of every stretch of steps with that input clipped."""
        out = []
        for i, name in enumerate(self.inputs):
            on = self.any[:, i]
            edges = np.flatnonzero(np.diff(np.concatenate([[False], on, [False]]).astype(int)))
            for a, b in zip(edges[::2], edges[1::2], strict=True):
                out.append((name, float(self.t[a]), float(self.t[b]) if b < self.t.size else t_end))
        return tuple(sorted(out, key=lambda x: x[1]))

    def events(self, *, merge_s: float = EVENT_MERGE_S) -> list[tuple[float, str, str]]:
        """A warning for each episode of an input held by a position or a rate limit, with its duration and the
        steps it held; a limit that lets go for less than ``merge_s`` [s] and clips again continues its episode
        (no event for each flicker)."""
        ev = []
        step = float(self.t[1] - self.t[0]) if self.t.size > 1 else 0.0
        for i, name in enumerate(self.inputs):
            lo, hi, r = self.lo[i], self.hi[i], self.rate_per_s[i]
            for kind, flags in (("position", self.position[:, i]), ("rate", self.rate[:, i])):
                edges = np.flatnonzero(np.diff(np.concatenate([[False], flags, [False]]).astype(int)))
                episodes: list[list[int]] = []  # [first step, one past the last step, steps held]
                for a, b in zip(edges[::2], edges[1::2], strict=True):
                    if episodes and self.t[a] - self.t[episodes[-1][1] - 1] < merge_s:
                        episodes[-1][1], episodes[-1][2] = b, episodes[-1][2] + (b - a)
                    else:
                        episodes.append([a, b, b - a])
                for a, b, held in episodes:
                    d = self.demand[a, i]
                    lasting = f"for {float(self.t[b - 1] - self.t[a]) + step:.3g} s ({held} step(s))"
                    if kind == "position":
                        text = (f"{name} at its position limit {lasting}: demand {d:+.3g} outside "
                                f"[{lo:+.3g}, {hi:+.3g}] (deviation from trim)")
                    else:
                        text = f"{name} rate-limited at {r:g}/s {lasting} (demand {d:+.3g}, deviation from trim)"
                    ev.append((float(self.t[a]), "WARN", text))
        return sorted(ev, key=lambda e: e[0])
