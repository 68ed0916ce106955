"""The one place for flightsmc's shared constants and defaults (tunables of one method stay in its options).

Bounds on user input live in :mod:`flightsmc.safe_io`; each design method's own defaults live in its
options dataclass. What is shared between modules is here, once.
"""

from __future__ import annotations

__all__ = ["DEFAULT_CONTROLLER_HZ", "DEFAULT_MAX_POLE", "ZERO_TOL", "FPS_PER_KT", "MAX_DURATION_S"]

#: The rate a law runs at unless told otherwise [Hz]: the F-16's digital flight control computer runs at 64 Hz.
DEFAULT_CONTROLLER_HZ = 60.0

#: Fastest closed-loop pole [rad/s] allowed by default: |λ| dt = 0.3 for a 100 Hz controller.
DEFAULT_MAX_POLE = 30.0

#: Zeros with real part above -ZERO_TOL are treated as not strictly stable (minimum phase needs Re z < -tol).
ZERO_TOL = 1e-7

#: The lag [s] through which the runners' ideal model sees a pilot's demand (a step then ramps the feedforward in
#: place of jumping it: :meth:`~flightsmc.ideal_model.IdealModel.with_command_lag`).
COMMAND_LAG_S = 0.1
#: The runners' ideal model weighs each input by this share of its range (the ū of
#: :func:`~flightsmc.ideal_model.lqr_ideal_model`).
MODEL_INPUT_SHARE = 0.25

#: Feet per second in one knot (1852 m / 3600 s / 0.3048 m).
FPS_PER_KT = 1852.0 / 3600.0 / 0.3048

#: The longest flight or simulation accepted [s].
MAX_DURATION_S = 3600.0
