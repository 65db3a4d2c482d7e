"""What an exploration loop returns: the strokes, the estimate after each, why it stopped.

Frozen dataclasses with JSON-ready ``to_dict()`` (the traces and clouds stay
out: they go to files), made by the loops of :mod:`robot_bridge.active_exploration`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np

from friction_model.estimated_cloud import EstimatedCloud
from friction_model.face_strokes import StrokeProposal
from friction_model.haptics import HapticTrace, concatenate_traces
from friction_model.pointcloud import PointCloud

__all__ = ["StopReason", "StrokeStep", "ActiveResult", "ExploreToGraspResult"]


class StopReason(enum.Enum):
    """Why a loop stopped."""

    THRESHOLD = "threshold"            # area-weighted SD below the threshold
    BUDGET = "budget"                  # every stroke of the budget spent
    NO_STROKE = "no_stroke"            # no valid stroke left on the top surface
    EXPLORE_FAILED = "explore_failed"  # the robot refused every proposed stroke
    CONVERGED = "converged"            # lower-bound grasp quality stopped rising
    CONTACTS_KNOWN = "contacts_known"  # the best grasps' contacts are already certain


@dataclass(frozen=True, eq=False)
class StrokeStep:
    """One stroke and the estimate made with it and every stroke before it.

    Attributes
    ----------
    start, end : (3,) float64
        The path run, base frame, m.
    proposal : StrokeProposal or None
        What the planner expected (None for a stroke given by the caller).
    trace : HapticTrace
        This stroke's samples.
    estimated : EstimatedCloud
        Estimate from all strokes up to this one.
    summary : dict
        :func:`friction_model.estimate_friction`'s JSON-ready summary.
    area_weighted_sd : float
        Of ``estimated``.
    seconds : dict
        Wall time of ``explore``, ``estimate`` and ``propose`` (of the next stroke).
    """

    start: np.ndarray
    end: np.ndarray
    proposal: StrokeProposal | None
    trace: HapticTrace
    estimated: EstimatedCloud
    summary: dict
    area_weighted_sd: float
    seconds: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the JSON-ready form (the trace and cloud stay out: they go to files)."""
        return {"start": [float(x) for x in self.start], "end": [float(x) for x in self.end],
                "proposal": None if self.proposal is None else self.proposal.to_dict(),
                "n_samples": len(self.trace), "summary": self.summary,
                "area_weighted_sd": float(self.area_weighted_sd),
                "seconds": {k: float(v) for k, v in self.seconds.items()}}


@dataclass(frozen=True, eq=False)
class ActiveResult:
    """The strokes of an exploration loop and the estimate after each.

    Attributes
    ----------
    steps : tuple of StrokeStep
    stop_reason : StopReason
    cloud : PointCloud
        The captured scene every estimate was made from.
    failed : tuple of dict
        Strokes the robot refused: ``start``, ``end``, ``error``, ``up`` (the face normal).
    method : str
        ``"active"`` or ``"random"``.
    """

    steps: tuple
    stop_reason: StopReason
    cloud: PointCloud
    failed: tuple = ()
    method: str = "active"

    @property
    def estimated(self) -> EstimatedCloud:
        """The last estimate (all strokes)."""
        return self.steps[-1].estimated

    @property
    def trace(self) -> HapticTrace:
        """All strokes as one trace."""
        return concatenate_traces([s.trace for s in self.steps])

    @property
    def area_weighted_sds(self) -> list[float]:
        """Area-weighted SD after each stroke."""
        return [s.area_weighted_sd for s in self.steps]

    def to_dict(self) -> dict:
        """Return the JSON-ready form."""
        return {"method": self.method, "n_strokes": len(self.steps),
                "stop_reason": self.stop_reason.value,
                "area_weighted_sd": self.area_weighted_sds,
                "strokes": [s.to_dict() for s in self.steps],
                "failed": [dict(f) for f in self.failed]}


@dataclass(frozen=True, eq=False)
class ExploreToGraspResult:
    """Explore-to-grasp: strokes, the lower-bound quality after each, the final grasps.

    Attributes
    ----------
    steps : tuple of StrokeStep
    best_quality : tuple of float
        Best ``lcb:<k>`` grasp quality after each stroke (0 when none found).
    top_quality : tuple of float
        Mean quality of the top grasps after each stroke.
    contact_sd : tuple of float
        Largest predicted friction SD at the top grasps' contacts after each stroke.
    grasps : tuple of Grasp
        The final plan (best first).
    stop_reason : StopReason
    mesh : FrictionMesh
        The final mesh.
    friction_mode : str
    failed : tuple of dict
    """

    steps: tuple
    best_quality: tuple
    top_quality: tuple
    contact_sd: tuple
    grasps: tuple
    stop_reason: StopReason
    mesh: object
    friction_mode: str
    failed: tuple = ()

    @property
    def estimated(self) -> EstimatedCloud:
        """The last estimate (all strokes)."""
        return self.steps[-1].estimated

    def to_dict(self) -> dict:
        """Return the JSON-ready form (grasps as :meth:`Grasp.to_dict`)."""
        return {"n_strokes": len(self.steps), "stop_reason": self.stop_reason.value,
                "friction_mode": self.friction_mode,
                "best_quality": [float(q) for q in self.best_quality],
                "top_quality": [float(q) for q in self.top_quality],
                "contact_sd": [float(s) for s in self.contact_sd],
                "area_weighted_sd": [s.area_weighted_sd for s in self.steps],
                "strokes": [s.to_dict() for s in self.steps],
                "grasps": [g.to_dict() for g in self.grasps],
                "failed": [dict(f) for f in self.failed]}
