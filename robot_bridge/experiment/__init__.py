"""The paper's experiments: every object through the service, scored against ground truth."""

from .runner import ObjectRun, RunConfig, run_object
from .scoring import EstimationScore, score_estimate

__all__ = ["EstimationScore", "ObjectRun", "RunConfig", "run_object", "score_estimate"]
