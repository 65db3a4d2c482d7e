"""The hold margin's parameters: the trial's grip and path, the contact model, and p_hold's
uncertainty terms, each default with the reason for its value.

:class:`HoldParams` is what :mod:`grasp_service.hold` (the margin's LP) and
:mod:`grasp_service.hold_probability` (p_hold) take; the planner and the service build it
from a request's fields.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fgrasp_core.checks import InputError, check_array
from fgrasp_core.tolerances import ROTATION_TOLERANCE

from .contact_patch import PatchParams
from .material_com import DENSITY_PRIOR, check_density_range
from .object_mass import check_mass_value
from .params import METRIC
from .quality import QualityParams

__all__ = ["HoldParams", "DEFAULT_GRIP_FORCE", "MAX_GRIP_FORCE", "GRAVITY",
           "PANDA_START_ROTATION", "DEFAULT_COM_SPREAD", "DEFAULT_MU_MODEL_SD", "DEFAULT_N_COM",
           "TORSION_MODELS", "DEFAULT_TORSION_MODEL", "DEFAULT_PAD_FRICTION"]

#: Grip force (N) of the trial (the paper's 20 N, the Panda's finger limit).
DEFAULT_GRIP_FORCE = 20.0
#: Largest grip force (N) accepted.
MAX_GRIP_FORCE = 1000.0
#: m/s^2.
GRAVITY = 9.81
#: ``world_from_gripper`` rotation of the Panda hand at the trial's start pose
#: (``robot_bridge.sim.panda.HOME_Q``): approach straight down, last joint vertical.
PANDA_START_ROTATION = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
#: p_hold's centre-of-mass uncertainty: the standard deviation of the centre of mass
#: about the uniform-density one, as a fraction of the object's half extent along each
#: of its principal axes (:func:`grasp_service.object_mass.com_offsets`). Calibrated by
#: ``benchmarks/tune_hold.py moments`` on the tuning objects (generated, uneven
#: per-material density, seeds 0-29): the RMS of the true centre of mass's offset from the
#: assumed one, in those units, over 28 objects, was 0.080 (largest 0.30). See the README.
DEFAULT_COM_SPREAD = 0.08
#: p_hold's model error of the friction, added in quadrature to each contact's estimated
#: standard deviation. Calibrated with :data:`DEFAULT_COM_SPREAD`: the value that gives the
#: estimate's standardised error at the tuning trials' 576 contacts a unit mean square
#: (3.3 without it: the map's variance is over-confident), 0.133.
DEFAULT_MU_MODEL_SD = 0.13
#: Centre-of-mass hypotheses p_hold's draws are shared among (draw ``d`` takes
#: hypothesis ``d mod n_com``): each hypothesis costs LPs, and 8 x 32 draws kept the
#: estimate within the exactness checks (tests/grasp_service/test_hold_probability.py).
#: With the material hypotheses (:mod:`grasp_service.material_com`) 8 also had the least
#: log loss of {4, 8, 16, 32} on the tuning objects (``benchmarks/tune_hold.py
#: materials``, seeds 0-29; ``benchmarks/results/tune_hold_materials.json``).
DEFAULT_N_COM = 8
#: The hold model's torsion levers: one for every contact, or each contact's from its patch.
TORSION_MODELS = ("uniform", "patch")
#: The default of :attr:`HoldParams.torsion_model`: ``uniform``. With the identified
#: finger (the grasp study's, which asks for ``patch``) the patch model measured better
#: (generated strips and cylinders: RMS log error of the critical offset 0.42 against
#: 1.62; the last full study's trials re-scored: p_hold's AUC 0.83 -> 0.89), but with the
#: default soft point finger (r_c 5 mm, no pad) p_hold's AUC fell (0.79 -> 0.72) while
#: hold's rose (0.79 -> 0.83): not better, so not the default (README, "Torsion where the
#: pad does not lie flat").
DEFAULT_TORSION_MODEL = "uniform"


#: The default of :attr:`HoldParams.pad_friction`: on. Chosen on the tuning objects
#: (generated, uneven density, seeds 0-29: 284 executed grasps) by p_hold's log loss,
#: 0.842 with the pad's friction against 0.864 with the nearest face's (AUC 0.756 against
#: 0.744); on the held-out seeds 1000-1029 (279 grasps) 1.167 against 1.172
#: (``benchmarks/tune_hold.py pad-friction``, ``benchmarks/results/pad_friction.json``).
#: The pad spans 17 x 17 mm; across a material boundary the contact point's friction is
#: not the one the pad gets.
DEFAULT_PAD_FRICTION = True


@dataclass(frozen=True, eq=False)
class HoldParams:
    """Parameters of the hold margin and of its probability.

    Attributes
    ----------
    grip_force : float
        Largest normal force of each finger, N (the trial closes at 20 N).
    rotate_angle : float
        Rotation of the last joint in the test, rad (the trial's pi/2).
    path_step : float
        Largest angle between two sampled orientations, rad (15 degrees).
    start_rotation : (3, 3) float
        ``world_from_gripper`` rotation at the test's start pose.
    gravity : float
        m/s^2.
    num_edges, contact_radius
        The contact model (as the Ferrari-Canny metric's): cone edges, and the
        radius ``r_c`` (m) of the soft finger's torsion ``gamma = (2/3) mu r_c``.
    patch_radius : float
        Half-size ``a`` (m) of a flat finger pad's contact patch: the normal force
        may act anywhere within ``a`` of the contact, so the finger also resists
        moments about the contact's tangent axes up to ``a f_n``, independently
        of its friction (four moment columns ``[0 ; +/- a t_k x n]`` whose weights
        sum to at most the finger's normal force). 0 (the default): the soft point
        contact of the Ferrari-Canny metric, no such moments.
    n_draws : int
        Friction draws of :func:`grasp_service.hold_probability.hold_probability`.
    seed : int
        Seed of those draws (the same draws for every grasp).
    com_spread : float
        p_hold's centre-of-mass uncertainty, a fraction of the half extents
        (:data:`DEFAULT_COM_SPREAD`); 0: the uniform-density centre of mass is trusted.
    mu_model_sd : float
        p_hold's friction model error (:data:`DEFAULT_MU_MODEL_SD`), added in
        quadrature to each contact's standard deviation.
    n_com : int
        Centre-of-mass hypotheses the draws share (:data:`DEFAULT_N_COM`; one when
        ``com_spread`` is 0 and the materials are not used).
    material_com : bool
        Draw the centre of mass (and, with neither a mass nor a density given, the mass)
        from the mesh's material parts and a density prior when the mesh carries
        material labels of two or more materials
        (:mod:`grasp_service.material_com`); the generic ``com_spread`` then does not
        apply. False: the generic spread always.
    density_range : (float, float)
        kg/m^3, the log-uniform prior of each material's density
        (:data:`grasp_service.material_com.DENSITY_PRIOR`).
    torsion_model : {"uniform", "patch"}
        ``uniform``: every contact's torsion lever is ``contact_radius``; ``patch``:
        each contact's lever comes from the patch its pad gets on the mesh
        (:func:`grasp_service.contact_patch.torsion_levers`, ``contact_radius`` being
        the full pad's), where the caller has the mesh (:func:`score_grasps
        <grasp_service.hold_scores.score_grasps>`, the planner).
    patch_gap, patch_floor : float
        The patch model's gap and single-point lever (m,
        :class:`grasp_service.contact_patch.PatchParams`).
    patch_flat_curvature : float
        The patch model's flatness limit (1/m, ``PatchParams.flat_curvature``).
    pad_friction : bool
        With the ``patch`` model, each contact's friction (the hold margin's, through
        the friction mode, and p_hold's mean and variance) is that of the faces its pad
        bears on (:func:`grasp_service.contact_patch.pad_friction`) instead of the
        nearest face's. :data:`DEFAULT_PAD_FRICTION`. No effect with ``uniform``.
    """

    grip_force: float = DEFAULT_GRIP_FORCE
    rotate_angle: float = math.pi / 2
    path_step: float = math.radians(15.0)
    start_rotation: np.ndarray = field(default_factory=lambda: PANDA_START_ROTATION.copy())
    gravity: float = GRAVITY
    num_edges: int = METRIC.num_edges
    contact_radius: float = METRIC.contact_radius
    patch_radius: float = 0.0
    n_draws: int = 256
    seed: int = 0
    com_spread: float = DEFAULT_COM_SPREAD
    mu_model_sd: float = DEFAULT_MU_MODEL_SD
    n_com: int = DEFAULT_N_COM
    material_com: bool = True
    density_range: tuple = DENSITY_PRIOR
    torsion_model: str = DEFAULT_TORSION_MODEL
    patch_gap: float = PatchParams.gap
    patch_floor: float = PatchParams.floor
    patch_flat_curvature: float = PatchParams.flat_curvature
    pad_friction: bool = DEFAULT_PAD_FRICTION

    def patch_params(self) -> PatchParams:
        """Return the patch model's :class:`~grasp_service.contact_patch.PatchParams`."""
        return PatchParams(gap=self.patch_gap, floor=self.patch_floor,
                           flat_curvature=self.patch_flat_curvature)

    def __post_init__(self):
        if self.torsion_model not in TORSION_MODELS:
            raise InputError(f"torsion_model: must be one of {', '.join(TORSION_MODELS)}, got "
                             f"{self.torsion_model!r}", field="torsion_model", code="format")
        self.patch_params()
        object.__setattr__(self, "grip_force",
                           check_mass_value(self.grip_force, "grip_force", "N", MAX_GRIP_FORCE))
        QualityParams(self.num_edges, self.contact_radius)
        for name, lo, hi in (("patch_radius", 0.0, 0.05),
                             ("rotate_angle", -2 * math.pi, 2 * math.pi),
                             ("path_step", 1e-3, math.pi), ("gravity", 1e-3, 100.0),
                             ("com_spread", 0.0, 2.0), ("mu_model_sd", 0.0, 2.0)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) \
                    or not lo <= v <= hi:
                raise InputError(f"{name}: must be a number in [{lo:g}, {hi:g}], got {v!r}",
                                 field=name, code="range")
        R = check_array(self.start_rotation, "start_rotation", (3, 3))
        if not np.allclose(R @ R.T, np.eye(3), atol=ROTATION_TOLERANCE) or np.linalg.det(R) < 0:
            raise InputError("start_rotation: not a rotation matrix", field="start_rotation",
                             code="format")
        object.__setattr__(self, "start_rotation", R)
        object.__setattr__(self, "density_range", check_density_range(self.density_range))
        if not isinstance(self.pad_friction, bool | np.bool_):
            raise InputError(f"pad_friction: expected true or false, got "
                             f"{self.pad_friction!r}", field="pad_friction", code="format")
        if not isinstance(self.material_com, bool | np.bool_):
            raise InputError(f"material_com: expected true or false, got "
                             f"{self.material_com!r}", field="material_com", code="format")
        if isinstance(self.n_draws, bool) or int(self.n_draws) != self.n_draws \
                or not 1 <= self.n_draws <= 10_000:
            raise InputError(f"n_draws: must be an integer in [1, 10000], got "
                             f"{self.n_draws!r}", field="n_draws", code="range")
        if isinstance(self.n_com, bool) or not isinstance(self.n_com, int | np.integer) \
                or not 1 <= self.n_com <= min(64, self.n_draws):
            raise InputError(f"n_com: must be an integer in [1, min(64, n_draws)], got "
                             f"{self.n_com!r}", field="n_com", code="range")
