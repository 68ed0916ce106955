"""Mass and centre-of-gravity changes of a JSBSim model in flight (uncertainty draws, ``fly --cg-shift-in``).

The weight changes through the fuel on board (shared by the tanks in proportion to their contents,
bounded by their capacity); the CG then moves along x by moving the model's first point mass
(``inertia/pointmass-location-X-inches``; the F-16's 230 lbs pilot), whose weight is kept. Moving
230 lbs by ~270 in for a 3 in shift also raises I_yy by ~6 %: part of the uncertainty.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import SimulationError

__all__ = ["apply_mass_change", "MASS_PROPERTIES"]

#: Largest CG shift, as a fraction of the model's mean aerodynamic chord (``metrics/cbarw-ft``): aircraft fly with
#: their CG inside about a quarter of the chord.
MAX_CG_SHIFT_MAC = 0.25

#: The properties a mass or CG change needs in the model.
MASS_PROPERTIES = ("inertia/pointmass-weight-lbs", "inertia/pointmass-location-X-inches",
                   "propulsion/tank/contents-lbs")


def apply_mass_change(session: Any, mass_delta_lbs: float, cg_shift_in: float) -> dict[str, float]:
    """Change the weight by ``mass_delta_lbs`` through the fuel on board, then move point mass 0 so
    that the CG ends ``cg_shift_in`` [in] aft of where it was; returns the properties written.

    Raises
    ------
    SimulationError
        If the model carries too little fuel, a tank would overflow, or it has no point mass.
    """
    s = session
    for name, value in (("mass_delta_lbs", mass_delta_lbs), ("cg_shift_in", cg_shift_in)):
        if not math.isfinite(value):
            raise SimulationError(f"{name}: expected a finite number, got {value!r}")
    mac_in = 12.0 * s.get("metrics/cbarw-ft") if s.has("metrics/cbarw-ft") else math.inf
    if abs(cg_shift_in) > MAX_CG_SHIFT_MAC * mac_in:
        raise SimulationError(f"cg_shift_in={cg_shift_in:g} in: more than {MAX_CG_SHIFT_MAC:g} of the model's mean "
                              f"aerodynamic chord ({mac_in:.4g} in) from its CG; the aircraft cannot fly there")
    written: dict[str, float] = {}
    W, cg = s.get("inertia/weight-lbs"), s.get("inertia/cg-x-in")
    if mass_delta_lbs:
        tanks = []
        while s.has(f"propulsion/tank[{len(tanks)}]/contents-lbs"):
            tanks.append(len(tanks))
        fuel = {i: s.get(f"propulsion/tank[{i}]/contents-lbs") for i in tanks}
        total = sum(fuel.values())
        if not total > 0 or mass_delta_lbs < -total:
            raise SimulationError(f"mass_delta_lbs={mass_delta_lbs:g}: the model carries {total:g} lbs of fuel, "
                                  "which is what a mass change is taken from or added to")
        x_fuel = sum(c * s.get(f"propulsion/tank[{i}]/x-position") for i, c in fuel.items()) / total
        for i, c in fuel.items():
            prop = f"propulsion/tank[{i}]/contents-lbs"
            want = c * (1.0 + mass_delta_lbs / total)
            s.set(prop, want)
            if abs(s.get(prop) - want) > 1e-6 * max(1.0, want):
                raise SimulationError(f"mass_delta_lbs={mass_delta_lbs:g}: tank {i} holds at most {s.get(prop):g} "
                                      f"lbs, {want:g} asked")
            written[prop] = want
        cg = (cg * W + mass_delta_lbs * x_fuel) / (W + mass_delta_lbs)
        W += mass_delta_lbs
    if cg_shift_in:
        w0, x0 = s.get("inertia/pointmass-weight-lbs"), s.get("inertia/pointmass-location-X-inches")
        if not w0 > 0:
            raise SimulationError("cg_shift_in needs a point mass of positive weight (inertia/pointmass-weight-lbs)")
        written["inertia/pointmass-location-X-inches"] = x0 + cg_shift_in * W / w0
        s.set("inertia/pointmass-location-X-inches", written["inertia/pointmass-location-X-inches"])
    return written
