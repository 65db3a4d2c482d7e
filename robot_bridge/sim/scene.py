"""The pybullet world: a table, the Franka Panda and one library object.

The world frame is the robot base frame: the Panda's base sits at the origin on
the table top (z = 0). The object is one multibody with one link per part,
joined by fixed joints, each link with its own lateral friction, spinning
friction and colour, so a contact's ``linkIndex`` names the part touched.
Contact friction in pybullet is the product of both links' lateral friction;
the Panda's fingers keep 1.0, so a measured mu equals the part's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..objects.types import ObjectSpec
from .quaternions import matrix_from_quat, quat_from_matrix

__all__ = ["Scene", "build_scene", "object_pose", "pose_to_pb", "pose_from_pb",
           "TIME_STEP", "TABLE_FRICTION", "TABLE_RGB", "FINGER_FRICTION",
           "FINGER_SPINNING_FRICTION", "hertz_torsion_lever", "FINGER_PAD_MODULUS",
           "FINGER_PAD_POISSON", "GRASP_SURFACE_RADIUS", "TABLE_TOP_Z", "WORKSPACE_BOX",
           "camera_target"]

#: Physics step (s); pybullet's default, at which the Panda model is tuned.
TIME_STEP = 1.0 / 240.0
#: Lateral friction of the table top: 1.0, so an object part rests on it with its own mu
#: (at 0.5 a glazed mug skated away from the first finger that touched it).
TABLE_FRICTION = 1.0
TABLE_RGB = (0.55, 0.52, 0.48)
TABLE_HALF = (0.6, 0.6, 0.025)
TABLE_CENTRE = (0.35, 0.0, -0.025)
#: Height (m) of the table plane in the base frame: the support plane a robot knows
#: from its calibration.
TABLE_TOP_Z = 0.0
#: The workspace, ``[[x, y, z] min, [x, y, z] max]`` in the base frame (m): the part of
#: the table in front of the robot where objects are put (the library rests them at
#: x = 0.45-0.5 m), from the table plane up. Like the table plane it is known to a
#: robot without seeing the object; the camera aims at it and crops to it, never at
#: the object's pose.
WORKSPACE_BOX = ((0.2, -0.3, TABLE_TOP_Z - 0.02), (0.8, 0.3, TABLE_TOP_Z + 0.45))
#: Finger lateral friction: 1.0 so contact friction equals the object part's.
FINGER_FRICTION = 1.0
#: Young's modulus (Pa) and Poisson ratio of the finger pads: a stiff engineering
#: polymer (the Panda's stock fingertips are moulded plastic); polyamide 6 and ABS have
#: E = 2-3 GPa, nu = 0.35-0.40 (MatWeb / CES EduPack polymer data sheets).
FINGER_PAD_MODULUS = 2.5e9
FINGER_PAD_POISSON = 0.35
#: Radius of curvature (m) of the object's surface where a finger grasps it, for the
#: Hertz patch: the library's curved grasped parts (mug and cup bodies, handles,
#: roller) have radii of 2-4 cm; the patch grows only as R^(1/3).
GRASP_SURFACE_RADIUS = 0.03
#: Grasp force (N) the patch is computed at: the paper's (and the trials') 20 N.
GRASP_FORCE_FOR_PATCH = 20.0


def hertz_torsion_lever(force: float, radius: float, modulus: float, poisson: float) -> float:
    """Return the torsional friction lever (m) of a Hertzian contact: ``M_max / (mu P)``.

    A finger pad pressed with ``force`` P (N) on a surface of curvature ``radius`` R
    (m), pad modulus E (Pa) and Poisson ratio nu, the object far stiffer than the pad:
    contact radius ``a = (3 P R / (4 E*))^(1/3)`` with ``E* = E / (1 - nu^2)``
    (Johnson, *Contact Mechanics*, CUP 1985, ch. 4), and in full slip the largest
    couple about the normal is ``M = (3 pi / 16) mu P a`` (the Hertz pressure
    ``p0 sqrt(1 - r^2/a^2)`` integrated; Johnson 1985 ch. 7, Popov, *Contact Mechanics
    and Friction*, 2010, ch. 8). Bullet's spinning friction is this lever.
    """
    e_star = modulus / (1.0 - poisson**2)
    a = (3.0 * force * radius / (4.0 * e_star)) ** (1.0 / 3.0)
    return 3.0 * np.pi / 16.0 * a


#: Finger spinning friction (m), a physical value independent of the planner's
#: soft-finger ``r_c`` (a planner parameter, 5 mm by default): the Hertz lever of the
#: polymer pad at 20 N on a 3 cm radius, about 0.32 mm. Bullet combines ``s_a mu_b +
#: s_b mu_a``; with the parts at pybullet's default 0 one contact point resists torsion
#: up to ``s mu_part f_n``. A pad flat on a face or along a cylinder touches at several
#: manifold points, whose lateral friction resists torsion on its own. (The Panda
#: URDF's 0.1 would be a 15 cm patch, so no grasp would ever twist.)
FINGER_SPINNING_FRICTION = hertz_torsion_lever(GRASP_FORCE_FOR_PATCH, GRASP_SURFACE_RADIUS,
                                               FINGER_PAD_MODULUS, FINGER_PAD_POISSON)


def pose_to_pb(T: np.ndarray) -> tuple[list[float], list[float]]:
    """Return ``(position, q_xyzw)`` lists of a 4x4 pose for pybullet calls."""
    return list(map(float, T[:3, 3])), quat_from_matrix(T[:3, :3])


def pose_from_pb(position, q_xyzw) -> np.ndarray:
    """Return the 4x4 pose of a pybullet ``(position, q_xyzw)`` pair."""
    T = np.eye(4)
    T[:3, :3] = matrix_from_quat(q_xyzw)
    T[:3, 3] = position
    return T


@dataclass(frozen=True, eq=False)
class Scene:
    """Handles of one built world.

    Attributes
    ----------
    client : int
        pybullet physics client id.
    robot, table, body : int
        Body ids of the Panda, the table and the object.
    spec : ObjectSpec
    part_links : tuple of tuple of int
        The object's link indices of each part (``spec.parts`` order); a part of
        more than 16 primitives spans several links.
    link_part : (n_links,) int32
        The part of each object link.
    gear : int
        The JOINT_GEAR constraint coupling the two fingers.
    """

    client: int
    robot: int
    table: int
    body: int
    spec: ObjectSpec
    part_links: tuple[tuple[int, ...], ...]
    link_part: np.ndarray
    gear: int


def _shape_args(prims, pb):
    kinds, half, radii, lengths, pos, orn = [], [], [], [], [], []
    for prim in prims:
        p, q = pose_to_pb(prim.object_from_shape)
        if prim.kind == "box":
            kinds.append(pb.GEOM_BOX)
            half.append(list(map(float, prim.size)))
            radii.append(0.0)
            lengths.append(0.0)
        elif prim.kind == "cylinder":
            kinds.append(pb.GEOM_CYLINDER)
            half.append([0.0, 0.0, 0.0])
            radii.append(float(prim.size[0]))
            lengths.append(float(2.0 * prim.size[1]))
        else:
            kinds.append(pb.GEOM_SPHERE)
            half.append([0.0, 0.0, 0.0])
            radii.append(float(prim.size[0]))
            lengths.append(0.0)
        pos.append(p)
        orn.append(q)
    return kinds, half, radii, lengths, pos, orn


#: pybullet keeps at most 16 children of a compound shape (createCollisionShapeArray
#: silently drops the rest, createVisualShapeArray crashes on more colours).
MAX_SHAPES_PER_LINK = 16


def _mesh_link(prim, pb, cid: int) -> tuple[int, int]:
    """Return ``(collision, visual)`` shape ids of one mesh primitive.

    The collision shape is the mesh itself when convex, else its V-HACD pieces
    (cached beside the object file); the visual is the mesh, coloured later.
    """
    from .mesh_shapes import collision_file, visual_file

    md = prim.mesh
    p, q = pose_to_pb(prim.object_from_shape)
    scale = [float(md.scale)] * 3
    col = pb.createCollisionShape(pb.GEOM_MESH, fileName=collision_file(md, pb),
                                  meshScale=scale, collisionFramePosition=p,
                                  collisionFrameOrientation=q, physicsClientId=cid)
    vis = pb.createVisualShape(pb.GEOM_MESH, fileName=visual_file(md), meshScale=scale,
                               visualFramePosition=p, visualFrameOrientation=q,
                               physicsClientId=cid)
    if col < 0 or vis < 0:
        raise RuntimeError(f"pybullet could not build the mesh {md.file!r} ({md.selector})")
    return col, vis


def _load_object(spec: ObjectSpec, world_from_object: np.ndarray, pb, cid: int
                 ) -> tuple[int, tuple[tuple[int, ...], ...]]:
    coll, vis, masses, com, owner = [], [], [], [], []
    part_links: list[tuple[int, ...]] = []
    for i, part in enumerate(spec.parts):
        # analytic shapes share links (16 a link); every mesh is a link of its own
        prims = tuple(p for p in part.primitives if p.kind != "mesh")
        meshes = [p for p in part.primitives if p.kind == "mesh"]
        chunks = [prims[k:k + MAX_SHAPES_PER_LINK]
                  for k in range(0, len(prims), MAX_SHAPES_PER_LINK)]
        vol = sum(p.volume for p in part.primitives)
        links = []
        for prim in meshes:
            c, v = _mesh_link(prim, pb, cid)
            coll.append(c)
            vis.append(v)
            masses.append(part.mass * prim.volume / vol)
            com.append(list(map(float, prim.center())))
            links.append(len(owner))
            owner.append(i)
        for chunk in chunks:
            kinds, half, radii, lengths, pos, orn = _shape_args(chunk, pb)
            coll.append(pb.createCollisionShapeArray(
                kinds, radii=radii, halfExtents=half, lengths=lengths,
                collisionFramePositions=pos, collisionFrameOrientations=orn,
                physicsClientId=cid))
            # colours are set per link afterwards: rgbaColors here crashes pybullet 3.2.7
            # for arrays of more than 16 shapes
            vis.append(pb.createVisualShapeArray(
                kinds, radii=radii, halfExtents=half, lengths=lengths, visualFramePositions=pos,
                visualFrameOrientations=orn, physicsClientId=cid))
            w = np.array([p.volume for p in chunk])
            c = np.array([p.object_from_shape[:3, 3] for p in chunk])
            masses.append(part.mass * float(w.sum()) / vol)
            com.append(list(map(float, (w[:, None] * c).sum(axis=0) / w.sum())))
            links.append(len(owner))
            owner.append(i)
        part_links.append(tuple(links))
    n = len(owner)
    p, q = pose_to_pb(world_from_object)
    # the base is a massless-looking anchor at the object frame; every part is one link
    # (or several, past 16 shapes) fixed to it with its link frame on the object frame
    body = pb.createMultiBody(
        baseMass=1e-3, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
        basePosition=p, baseOrientation=q,
        linkMasses=masses, linkCollisionShapeIndices=coll, linkVisualShapeIndices=vis,
        linkPositions=[[0.0, 0.0, 0.0]] * n, linkOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkInertialFramePositions=com, linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * n,
        linkParentIndices=[0] * n, linkJointTypes=[pb.JOINT_FIXED] * n,
        linkJointAxis=[[0.0, 0.0, 1.0]] * n, physicsClientId=cid)
    for link, i in enumerate(owner):
        part = spec.parts[i]
        pb.changeDynamics(body, link, lateralFriction=part.mu,
                          spinningFriction=part.spinning_friction, rollingFriction=0.0,
                          restitution=0.0, frictionAnchor=True, physicsClientId=cid)
        if part.texture is None:
            pb.changeVisualShape(body, link, rgbaColor=[*map(float, part.rgb), 1.0],
                                 physicsClientId=cid)
        else:
            # white base colour: the renderer multiplies it with the image
            tex = pb.loadTexture(part.texture, physicsClientId=cid)
            pb.changeVisualShape(body, link, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1],
                                 physicsClientId=cid)
    return body, tuple(part_links)


def build_scene(spec: ObjectSpec, world_from_object: np.ndarray, *, client: int,
                home_q: np.ndarray) -> Scene:
    """Build table, Panda (at ``home_q``, fingers coupled) and the object in ``client``.

    The client is reset first; gravity is -9.81 m/s^2 along z; the time step is
    :data:`TIME_STEP`.
    """
    import pybullet as pb
    import pybullet_data

    cid = client
    pb.resetSimulation(physicsClientId=cid)
    pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=cid)
    pb.setGravity(0, 0, -9.81, physicsClientId=cid)
    pb.setTimeStep(TIME_STEP, physicsClientId=cid)
    pb.setPhysicsEngineParameter(numSolverIterations=100, deterministicOverlappingPairs=1,
                                 physicsClientId=cid)
    tc = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=TABLE_HALF, physicsClientId=cid)
    tv = pb.createVisualShape(pb.GEOM_BOX, halfExtents=TABLE_HALF,
                              rgbaColor=[*TABLE_RGB, 1.0], physicsClientId=cid)
    table = pb.createMultiBody(0, tc, tv, TABLE_CENTRE, physicsClientId=cid)
    pb.changeDynamics(table, -1, lateralFriction=TABLE_FRICTION, physicsClientId=cid)
    robot = pb.loadURDF("franka_panda/panda.urdf", [0, 0, 0], [0, 0, 0, 1],
                        useFixedBase=True, physicsClientId=cid)
    for j, q in enumerate(home_q[:7]):
        pb.resetJointState(robot, j, float(q), physicsClientId=cid)
    for j in (9, 10):
        pb.resetJointState(robot, j, 0.04, physicsClientId=cid)
        pb.changeDynamics(robot, j, lateralFriction=FINGER_FRICTION,
                          spinningFriction=FINGER_SPINNING_FRICTION, physicsClientId=cid)
    # the URDF's mimic tag is ignored by pybullet: couple the fingers with a gear
    gear = pb.createConstraint(robot, 9, robot, 10, jointType=pb.JOINT_GEAR,
                               jointAxis=[1, 0, 0], parentFramePosition=[0, 0, 0],
                               childFramePosition=[0, 0, 0], physicsClientId=cid)
    pb.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=50, physicsClientId=cid)
    body, part_links = _load_object(spec, world_from_object, pb, cid)
    link_part = np.full(sum(len(x) for x in part_links), -1, dtype=np.int32)
    for i, links in enumerate(part_links):
        link_part[list(links)] = i
    return Scene(cid, robot, table, body, spec, part_links, link_part, gear)


def camera_target(workspace=WORKSPACE_BOX) -> np.ndarray:
    """Return the (3,) point (m, base frame) the camera looks at: the centre of the
    workspace's floor, 4 cm above the table plane (where objects on it stand)."""
    lo, hi = np.asarray(workspace, dtype=np.float64)
    return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, TABLE_TOP_Z + 0.04])


def object_pose(scene: Scene) -> np.ndarray:
    """Return the (4, 4) ``world_from_object`` pose of the scene's object."""
    import pybullet as pb

    p, q = pb.getBasePositionAndOrientation(scene.body, physicsClientId=scene.client)
    return pose_from_pb(p, q)
