"""The Franka Panda hand as collision geometry, and collision checks against an object.

Gripper frame (DESIGN.md): +z the approach direction (palm towards fingertips),
+y the closing axis, origin midway between the fingertip pads. The hand is
three boxes - the palm and two fingers - and a box standing in for the wrist
flange, each an FCL object built once and moved with ``setTransform``
(rebuilding a query BVH per pose is ~25x slower; REFERENCES.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fgrasp_core.checks import InputError

__all__ = ["PandaHand", "GripperCollisionChecker", "LEGACY_HAND", "PANDA_MAX_WIDTH",
           "PALM_MARGIN", "WIDTH_ROUND_OFF", "width_refusal"]

#: The Franka Hand's largest finger opening (m): the planner's :attr:`PandaHand.max_width`,
#: and the widest grasp the simulated (``robot_bridge.sim``) and the real
#: (``robot_bridge.franka``) robot execute.
PANDA_MAX_WIDTH = 0.08
#: Round-off (m) by which a grasp's width may exceed :data:`PANDA_MAX_WIDTH` and still be
#: executed: a grasp planned at exactly the full opening reads a hair wider after its
#: contacts went through float arithmetic and JSON.
WIDTH_ROUND_OFF = 1e-9


#: Field metadata of the dimensions measured on the Panda's collision meshes (the
#: ``chosen`` of :func:`fgrasp_core.params.describe_groups`).
_MEASURED = {"chosen": "physics"}

#: The default of :attr:`PandaHand.palm_margin` (m); how it was chosen is the field's
#: ``why`` (``docs/parameters.md``, ``benchmarks/palm_margin.py``).
PALM_MARGIN = 0.006
_PALM_MARGIN_CHOICE = {
    "chosen": "tuned",
    "why": "m the planned surface must stay in front of the palm's face: a palm planned "
           "closer lands on the real rim (the mesh is a Poisson surface of a noisy "
           "cloud). Chosen on the generated tuning objects' executed grasps (seeds 0-29): "
           "the smallest margin whose kept grasps predicted to hold succeed within one "
           "trial of the best rate over 0-20 mm (0 mm 0.762, 6 mm 0.783, best 10 mm "
           "0.787); every palm-contact failure had the palm within 10 mm"}


def width_refusal(width: float, hand: str) -> str | None:
    """Return why a grasp ``width`` (m) wide cannot be executed by ``hand`` (its name in
    the message), or None when the hand opens that far."""
    if 0.0 <= width <= PANDA_MAX_WIDTH + WIDTH_ROUND_OFF:
        return None
    return (f"the grasp is {1000 * width:.0f} mm wide; {hand} opens "
            f"{1000 * PANDA_MAX_WIDTH:.0f} mm at most; the arm did not move")


@dataclass(frozen=True)
class PandaHand:
    """Dimensions of a parallel-jaw hand, metres, in the gripper frame.

    The defaults bound the Franka Panda hand's collision geometry (the convex
    hulls of ``hand.obj`` and ``finger.obj`` in pybullet's ``franka_panda/panda.urdf``,
    measured in the ``panda_grasptarget`` frame;
    tests/robot_bridge/test_hand_geometry.py checks it): 0-0.08 m opening;
    fingers 21 mm wide (x), up to 26 mm thick at the base (14.5 mm at the tip),
    their tips 7.5 mm past the grasp centre; the hand's body from 39 mm behind
    the grasp centre back to 131 mm, 0.208 m across the closing axis. Nothing
    of the hand may be nearer the object than these boxes say: a palm modelled
    5 mm too far back let grasps whose palm lands on a cup's rim pass the
    collision check.

    Attributes
    ----------
    max_width, min_width : float
        Range of finger openings at the contacts.
    finger_size : (3,) float
        Finger box extents along x, y (thickness, outwards from the inner
        face), z (length, from the palm's face to the fingertip).
    finger_z : float
        z of the finger box centre (fingertip pads centred at z = 0).
    palm_size : (3,) float
        Palm box extents; the palm (the hand's body) sits directly behind the
        fingers, its face at ``finger_z - finger_size[2] / 2``.
    wrist_size : (3,) float
        Box for the flange and last link above the palm.
    clearance : float
        Extra opening each side when approaching (pre-grasp), metres; the
        simulated and real executions open to ``width + 2 * clearance``.
    approach_distance : float
        The hand comes in along +z from this far back (the pre-grasp
        stand-off), metres; collision checks cover the whole path.
    palm_margin : float
        How far in front of the palm's face (m, along +z) the planned surface must
        stay clear (:data:`PALM_MARGIN`): the mesh is a Poisson surface of a noisy
        cloud, and a palm planned within a few mm of it lands on the real rim,
        where the object rests on the hand instead of between the fingers. 0: no
        margin (the palm may touch the mesh).
    """

    max_width: float = field(default=PANDA_MAX_WIDTH, metadata=_MEASURED)
    min_width: float = 0.002
    finger_size: tuple[float, float, float] = field(default=(0.021, 0.0265, 0.0465),
                                                    metadata=_MEASURED)
    finger_z: float = field(default=-0.01575, metadata=_MEASURED)
    palm_size: tuple[float, float, float] = field(default=(0.0635, 0.2085, 0.092),
                                                  metadata=_MEASURED)
    wrist_size: tuple[float, float, float] = field(default=(0.09, 0.09, 0.11),
                                                   metadata=_MEASURED)
    clearance: float = 0.01
    approach_distance: float = 0.10
    palm_margin: float = field(default=PALM_MARGIN, metadata=_PALM_MARGIN_CHOICE)

    def __post_init__(self):
        if not (np.isfinite(self.max_width) and 0.0 < self.max_width <= 0.3):
            raise InputError(f"max_width: expected an opening in (0, 0.3] m, got "
                             f"{self.max_width!r}", field="max_width", code="range")
        if not (np.isfinite(self.min_width) and 0.0 <= self.min_width < self.max_width):
            raise InputError(f"min_width: expected [0, max_width) m, got {self.min_width!r}",
                             field="min_width", code="range")
        if not (np.isfinite(self.clearance) and 0.0 <= self.clearance <= 0.05):
            raise InputError(f"clearance: expected [0, 0.05] m, got {self.clearance!r}",
                             field="clearance", code="range")
        if not (np.isfinite(self.palm_margin) and 0.0 <= self.palm_margin <= 0.05):
            raise InputError(f"palm_margin: expected [0, 0.05] m, got {self.palm_margin!r}",
                             field="palm_margin", code="range")
        if not (np.isfinite(self.approach_distance) and 0.0 <= self.approach_distance <= 0.5):
            raise InputError(f"approach_distance: expected [0, 0.5] m, got "
                             f"{self.approach_distance!r}", field="approach_distance",
                             code="range")

    def finger_offset(self) -> float:
        """Return the finger tip's z extent above the contact point (m)."""
        return self.finger_z + self.finger_size[2] / 2

    @property
    def palm_face_z(self) -> float:
        """Return the z of the palm's face (the plane the fingers stand on)."""
        return self.finger_z - self.finger_size[2] / 2

    @property
    def palm_z(self) -> float:
        """Return the z of the palm box centre."""
        return self.palm_face_z - self.palm_size[2] / 2

    @property
    def wrist_z(self) -> float:
        """Return the z of the wrist box centre."""
        return self.palm_z - self.palm_size[2] / 2 - self.wrist_size[2] / 2

    def boxes(self, opening: np.ndarray, *, swept: bool = False
              ) -> tuple[np.ndarray, np.ndarray]:
        """Return the hand's boxes for finger openings ``opening`` (b,) m.

        With ``swept``, each box is stretched back along -z by
        :attr:`approach_distance`: the volume it sweeps on the straight approach
        from the pre-grasp pose.

        Returns
        -------
        centers : (b, 4, 3) float
            Box centres in the gripper frame: palm, wrist, left, right finger.
        half_extents : (4, 3) float
        """
        opening = np.asarray(opening, dtype=np.float64)
        b = len(opening)
        fy = opening / 2 + self.finger_size[1] / 2
        centers = np.zeros((b, 4, 3))
        centers[:, 0, 2] = self.palm_z
        centers[:, 1, 2] = self.wrist_z
        centers[:, 2, 1], centers[:, 2, 2] = -fy, self.finger_z
        centers[:, 3, 1], centers[:, 3, 2] = fy, self.finger_z
        half = np.array([self.palm_size, self.wrist_size, self.finger_size,
                         self.finger_size]) / 2
        if swept:
            half[:, 2] += self.approach_distance / 2
            centers[:, :, 2] -= self.approach_distance / 2
        return centers, half

    def lowest_point(self, poses: np.ndarray, opening: np.ndarray) -> np.ndarray:
        """Return the smallest world z the hand reaches on its approach to each pose.

        Parameters
        ----------
        poses : (b, 4, 4) float
            ``world_from_gripper``.
        opening : (b,) float
        """
        centers, half = self.boxes(opening, swept=True)
        R = poses[:, :3, :3]
        c_world = np.einsum("bij,bkj->bki", R, centers) + poses[:, None, :3, 3]
        # A box's lowest z: centre z minus sum |R_zj| * half_j.
        reach = np.einsum("bj,kj->bk", np.abs(R[:, 2, :]), half)
        return (c_world[:, :, 2] - reach).min(axis=1)


#: The hand model of the first release, for comparisons: fingers 9.5 mm thick
#: and 54 mm long, the palm's face 44 mm behind the grasp centre (the simulated
#: Panda's is at 39 mm, its fingers up to 26 mm thick).
LEGACY_HAND = PandaHand(finger_size=(0.021, 0.0095, 0.054), finger_z=-0.017,
                        palm_size=(0.063, 0.204, 0.063))


@dataclass(eq=False)
class GripperCollisionChecker:
    """Checks hand poses, and the straight approach to them, against one object mesh (FCL).

    The object's BVH and the hand's (swept) box objects are built once; each
    query only moves the boxes.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    hand : PandaHand
    """

    vertices: np.ndarray
    faces: np.ndarray
    hand: PandaHand = field(default_factory=PandaHand)

    def __post_init__(self):
        import fcl

        self._fcl = fcl
        bvh = fcl.BVHModel()
        bvh.beginModel(len(self.vertices), len(self.faces))
        bvh.addSubModel(np.asarray(self.vertices, dtype=np.float64),
                        np.asarray(self.faces, dtype=np.int32))
        bvh.endModel()
        self._object = fcl.CollisionObject(bvh, fcl.Transform())
        _, half = self.hand.boxes(np.zeros(1), swept=True)
        self._boxes = [fcl.CollisionObject(fcl.Box(*(2 * h)), fcl.Transform()) for h in half]
        self._request = fcl.CollisionRequest()
        # The slab in front of the palm's face that the surface must stay out of.
        margin = self.hand.palm_margin
        self._slab = None if margin <= 0.0 else fcl.CollisionObject(
            fcl.Box(self.hand.palm_size[0], self.hand.palm_size[1], margin), fcl.Transform())

    def in_collision(self, poses: np.ndarray, opening: np.ndarray) -> np.ndarray:
        """Return which hand poses touch the object, at the pose or on the way to it.

        Parameters
        ----------
        poses : (b, 4, 4) float
            ``world_from_gripper`` in the mesh's frame.
        opening : (b,) float
            Finger opening, metres.

        Returns
        -------
        (b,) bool
        """
        poses = _check_poses(poses)
        fcl = self._fcl
        centers, _ = self.hand.boxes(opening, swept=True)
        R = poses[:, :3, :3]
        c_world = np.einsum("bij,bkj->bki", R, centers) + poses[:, None, :3, 3]
        out = np.zeros(len(poses), dtype=bool)
        # Fingers first: they are the parts that reach around the object.
        order = (2, 3, 0, 1)
        for i in range(len(poses)):
            Ri = R[i]
            for k in order:
                box = self._boxes[k]
                box.setTransform(fcl.Transform(Ri, c_world[i, k]))
                if fcl.collide(box, self._object, self._request, fcl.CollisionResult()):
                    out[i] = True
                    break
        return out

    def palm_too_close(self, poses: np.ndarray) -> np.ndarray:
        """Return which hand poses have the surface within ``hand.palm_margin`` in front
        of the palm's face (the slab of the palm's width and height, that deep).

        A pose :meth:`in_collision` passes has nothing behind the face, so this is the
        palm's clearance along the approach being under the margin. All False when the
        margin is 0.

        Parameters
        ----------
        poses : (b, 4, 4) float
            ``world_from_gripper`` in the mesh's frame.

        Returns
        -------
        (b,) bool
        """
        poses = _check_poses(poses)
        out = np.zeros(len(poses), dtype=bool)
        if self._slab is None:
            return out
        fcl = self._fcl
        centre = np.array([0.0, 0.0, self.hand.palm_face_z + self.hand.palm_margin / 2])
        for i, T in enumerate(poses):
            self._slab.setTransform(fcl.Transform(T[:3, :3], T[:3, :3] @ centre + T[:3, 3]))
            out[i] = fcl.collide(self._slab, self._object, self._request, fcl.CollisionResult())
        return out


def _check_poses(poses) -> np.ndarray:
    """Return ``poses`` as a (b, 4, 4) float64 array, or raise InputError naming them."""
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise InputError(f"poses: expected (b, 4, 4) array, got {poses.shape}",
                         field="poses", code="shape")
    return poses
