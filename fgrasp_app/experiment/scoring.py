"""Scores of an estimated friction map against the object's ground truth."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from friction_model.estimated_cloud import EstimatedCloud
from friction_model.haptics import HapticTrace
from robot_bridge.objects.geometry import part_index
from robot_bridge.objects.types import ObjectSpec

__all__ = ["EstimationScore", "score_estimate", "count_materials"]

# Points farther than this (m) from every part are not object surface (stray
# table or noise points); they are left out of the scores.
_SURFACE_DISTANCE = 0.01
# Trace samples within this distance (m) of a part count as touching it.
_TOUCH_DISTANCE = 0.006
# Parts whose true friction differs by less than this are one material.
_SAME_MATERIAL = 1e-6


def count_materials(mu_values: np.ndarray) -> int:
    """Return the number of distinct friction values (materials) among ``mu_values``."""
    v = np.sort(np.asarray(mu_values, dtype=np.float64))
    return int(1 + np.sum(np.diff(v) > _SAME_MATERIAL)) if len(v) else 0


@dataclass(frozen=True)
class EstimationScore:
    """How close an estimate is to the truth, and whether its variance is honest.

    Attributes
    ----------
    mae_explored, mae_unexplored : float
        Mean absolute error of ``mu`` on points of explored / unexplored
        regions (NaN when there are none).
    within_2sd : float
        Fraction of object points whose true ``mu`` lies within two predicted
        standard deviations of the estimate.
    sd_touched, sd_untouched : float
        Mean predicted standard deviation on points of materials the stroke
        touched / never touched (NaN when every material was touched).
    sd_untouched_over_touched : float
        Their ratio (NaN when every material was touched).
    materials_true, materials_found : int
    materials_touched : int
        Distinct materials the stroke's samples lie on.
    all_materials_touched : bool
        Every material with points in the cloud was touched.
    n_points : int
    per_material : list of dict
        For each true material: ``mu_true``, mean ``mu_est``, ``sd``, ``touched``.
    """

    mae_explored: float
    mae_unexplored: float
    within_2sd: float
    sd_touched: float
    sd_untouched: float
    sd_untouched_over_touched: float
    materials_true: int
    materials_found: int
    materials_touched: int
    all_materials_touched: bool
    n_points: int
    per_material: list

    def to_dict(self) -> dict:
        """Return the JSON-ready form (NaN becomes None)."""
        def clean(v):
            if isinstance(v, float) and not np.isfinite(v):
                return None
            if isinstance(v, list):
                return [{k: clean(x) for k, x in d.items()} for d in v]
            return v
        return {k: clean(v) for k, v in asdict(self).items()}


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


def score_estimate(obj: ObjectSpec, world_from_object: np.ndarray, estimated: EstimatedCloud,
                   trace: HapticTrace, *, materials_found: int) -> EstimationScore:
    """Return the scores of ``estimated`` for object ``obj`` posed at ``world_from_object``.

    Parameters
    ----------
    obj : ObjectSpec
    world_from_object : (4, 4) float
    estimated : EstimatedCloud
        In the world frame.
    trace : HapticTrace
        The stroke(s) the estimate was made from (world frame).
    materials_found : int
        Number of material components the estimator used.
    """
    part = part_index(obj, estimated.cloud.xyz, world_from_object=world_from_object,
                      max_distance=_SURFACE_DISTANCE)
    on = part >= 0
    mu_part = obj.mu
    truth = mu_part[part[on]]
    mu, sd, explored = estimated.mu[on], estimated.mu_sd[on], estimated.explored[on]
    err = np.abs(mu - truth)

    touched_parts = part_index(obj, trace.contact_xyz, world_from_object=world_from_object,
                               max_distance=_TOUCH_DISTANCE)
    touched_parts = np.unique(touched_parts[touched_parts >= 0])
    # A material is touched when any part with its friction was touched.
    material_of_part = np.searchsorted(np.unique(mu_part), mu_part)
    touched_materials = np.unique(material_of_part[touched_parts])
    point_material = material_of_part[part[on]]
    touched_point = np.isin(point_material, touched_materials)

    per_material = []
    for m, value in enumerate(np.unique(mu_part)):
        sel = point_material == m
        per_material.append({"mu_true": float(value), "mu_est": _mean(mu[sel]),
                             "sd": _mean(sd[sel]), "n_points": int(sel.sum()),
                             "touched": bool(m in touched_materials)})
    sd_t, sd_u = _mean(sd[touched_point]), _mean(sd[~touched_point])
    n_true = count_materials(mu_part)
    # a material the camera never saw (a foot ring under the object) cannot be touched
    visible = [m for m in range(len(per_material)) if per_material[m]["n_points"] > 0]
    return EstimationScore(
        mae_explored=_mean(err[explored]),
        mae_unexplored=_mean(err[~explored]),
        within_2sd=_mean((err <= 2.0 * sd).astype(float)),
        sd_touched=sd_t, sd_untouched=sd_u,
        sd_untouched_over_touched=(sd_u / sd_t if np.isfinite(sd_u) and sd_t > 0
                                   else float("nan")),
        materials_true=n_true, materials_found=int(materials_found),
        materials_touched=int(len(touched_materials)),
        all_materials_touched=bool(all(m in touched_materials for m in visible)),
        n_points=int(on.sum()), per_material=per_material)
