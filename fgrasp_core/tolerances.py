"""Numerical tolerances the packages share, one name per meaning.

Each is a float-arithmetic allowance, not a physical parameter (those are in
:mod:`friction_model.params`, :mod:`meshing.params`, :mod:`grasp_service.params`).
The values are those the code used inline before they were named; a name says
which of the meanings a literal had, so ``1e-12`` as a divisor's floor and
``1e-12`` as comparison slack are no longer the same number by accident.
"""

from __future__ import annotations

__all__ = ["DIVISION_FLOOR", "COMPARISON_SLACK", "NO_DIRECTION", "ROTATION_TOLERANCE"]

#: Smallest value a norm or a sum is divided by, so that normalising a zero vector
#: (a degenerate axis, an empty mixture component) gives zeros, not NaN; far below any
#: length (m), force (N) or weight the project divides by.
DIVISION_FLOOR = 1e-12
#: Slack on a comparison whose two sides are equal in exact arithmetic at the boundary
#: (a contact exactly on its friction cone's edge, an approach exactly at the tilt
#: limit): float round-off does not decide which side it falls on.
COMPARISON_SLACK = 1e-12
#: Norm below which a vector (a press direction, a horizontal part of a normal, the
#: component of one axis perpendicular to another) has no direction to take.
NO_DIRECTION = 1e-9
#: Largest entry of ``R R^T - I`` (and of the rows' round-off) a rotation matrix may show
#: and still count as a rotation: a pose read from JSON with 9 significant digits.
ROTATION_TOLERANCE = 1e-6
