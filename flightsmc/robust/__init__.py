"""Robust pole placement and the robustness measures of thesis §4.6 and Appendix C.

The package is layered one way (``pyproject.toml`` checks it):

- :mod:`~flightsmc.robust.regions`: :class:`PoleRegion`, where poles may go, and its one shrink rule;
- :mod:`~flightsmc.robust.measures`: :class:`RobustnessMeasures` (§4.6.2), :math:`K(W)` and the
  :math:`\\kappa_i`;
- :mod:`~flightsmc.robust.optimiser`: the residuals, Jacobians and Levenberg–Marquardt of the two searches;
- :mod:`~flightsmc.robust.placement`: :func:`place_output_feedback` and :func:`place_state_feedback`;
- :mod:`~flightsmc.robust.observer_gain`: the cost-refined state feedback of App. C.3/C.16 and the
  uncertainty distribution K of the observer design (Chapter 6).

The public names are re-exported here: ``from flightsmc.robust import PoleRegion`` keeps working.
"""

from .measures import RobustnessMeasures, eigenvalue_conditions, eigenvector_condition, robustness_measures
from .observer_gain import design_uncertainty_distribution, refined_state_feedback
from .placement import OutputFeedbackPlacement, StateFeedbackPlacement, place_output_feedback, place_state_feedback
from .regions import DEFAULT_REGION, PoleRegion

__all__ = [
    "DEFAULT_REGION",
    "OutputFeedbackPlacement",
    "PoleRegion",
    "RobustnessMeasures",
    "StateFeedbackPlacement",
    "design_uncertainty_distribution",
    "eigenvalue_conditions",
    "eigenvector_condition",
    "place_output_feedback",
    "place_state_feedback",
    "refined_state_feedback",
    "robustness_measures",
]
