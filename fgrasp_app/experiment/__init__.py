"""The paper's experiments: every object through the service, scored against ground truth."""

from fgrasp_core.lazy import lazy_exports

# Each public name -> the module defining it, imported on first use (fgrasp_core.lazy):
# ``import fgrasp_app.experiment`` loads none of them.
_WHERE = {
    "EstimationScore": ".scoring",
    "ObjectRun": ".runner",
    "RunConfig": ".runner",
    "run_object": ".runner",
    "score_estimate": ".scoring",
}

__all__ = list(_WHERE)
__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
