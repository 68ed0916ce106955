"""Backlash (hysteresis) between a command and its control surface, and its inverse.

JSBSim's actuator hysteresis (``<hysteresis_width> w`` of FGActuator) passes its input x to its
output y only when x has moved more than w/2 away from y:

.. code-block:: text

    y = x - w/2   if x > y + w/2
    y = x + w/2   if x < y - w/2
    y             otherwise (held)

A controller whose command reverses by less than w moves nothing, and no linear model holds that:
the c172x's elevator (w = 0.05 rad, 0.1246 of its normalised command) left its pitch attitude hunting
by 0.014-0.019 rad RMS in calm air under the static SMC (0.003-0.007 through the inverse), and the LQG's
elevator on its rate limit for 91 % of the steps at 100 KCAS in calm air (0.6 % through the inverse).

The inverse puts the surface where the runner wants it: it commands x = d + (w/2) σ, with σ the sign of
the desired position d's last move (0 until it first moves, from trim, where the surface and its
command agree). From the backlash's own model that makes y = d exactly after every move, and a
reversal costs a jump of w in x, which JSBSim's actuator lag ahead of the hysteresis smooths. The
catalogue gives w per input (``backlash``, :mod:`flightsmc.flight.aircraft`) in the command's unit.
"""

from __future__ import annotations

import math

from ..errors import SimulationError

__all__ = ["BacklashInverse", "backlash_output"]


def backlash_output(x: float, y: float, width: float) -> float:
    """One step of the backlash of the module notes: the output after input ``x`` from output ``y``."""
    half = 0.5 * width
    if x > y + half:
        return x - half
    if x < y - half:
        return x + half
    return y


class BacklashInverse:
    """The command x = d + (w/2) σ that puts a surface behind a backlash of width w at d.

    Parameters
    ----------
    width : float
        w, in the command's unit (>= 0).
    position : float
        The surface position to start from (the trim, where surface and command agree).

    Raises
    ------
    SimulationError
        If ``width`` is negative or not finite.
    """

    def __init__(self, width: float, position: float) -> None:
        if not (math.isfinite(width) and width >= 0.0):
            raise SimulationError(f"backlash width must be a finite number >= 0 (the command's unit), got {width!r}")
        self.half = 0.5 * float(width)
        self.position = float(position)
        self.direction = 0.0

    def command(self, desired: float) -> float:
        """The command for a surface at ``desired`` (and remember its direction of motion)."""
        if desired > self.position:
            self.direction = 1.0
        elif desired < self.position:
            self.direction = -1.0
        self.position = desired
        return desired + self.half * self.direction
