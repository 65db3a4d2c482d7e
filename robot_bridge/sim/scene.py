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
from scipy.spatial.transform import Rotation

from ..objects.library import ObjectSpec

__all__ = ["Scene", "build_scene", "object_pose", "pose_to_pb", "pose_from_pb",
           "TIME_STEP", "TABLE_FRICTION", "TABLE_RGB", "FINGER_FRICTION", "CONTACT_RADIUS",
           "FINGER_SPINNING_FRICTION"]

#: Physics step (s); pybullet's default, at which the Panda model is tuned.
TIME_STEP = 1.0 / 240.0
#: Lateral friction of the table top: 1.0, so an object part rests on it with its own mu
#: (at 0.5 a glazed mug skated away from the first finger that touched it).
TABLE_FRICTION = 1.0
TABLE_RGB = (0.55, 0.52, 0.48)
_TABLE_HALF = (0.6, 0.6, 0.025)
_TABLE_CENTRE = (0.35, 0.0, -0.025)
#: Finger lateral friction: 1.0 so contact friction equals the object part's.
FINGER_FRICTION = 1.0
#: Contact-patch radius of a finger pad (m), as the planner's soft-finger model.
CONTACT_RADIUS = 0.005
#: Finger spinning friction (m). Bullet combines ``s_a mu_b + s_b mu_a``; with the
#: parts at pybullet's default 0 a contact resists torsion up to
#: ``(2/3) r_c mu_part f_n``: the soft-finger limit the planner scores with. The
#: Panda URDF's 0.1 would be a 15 cm patch, so no grasp would ever twist.
FINGER_SPINNING_FRICTION = 2.0 / 3.0 * CONTACT_RADIUS


def pose_to_pb(T: np.ndarray) -> tuple[list[float], list[float]]:
    """Return ``(position, q_xyzw)`` lists of a 4x4 pose for pybullet calls."""
    return list(map(float, T[:3, 3])), list(map(float, Rotation.from_matrix(T[:3, :3]).as_quat()))


def pose_from_pb(position, q_xyzw) -> np.ndarray:
    """Return the 4x4 pose of a pybullet ``(position, q_xyzw)`` pair."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(np.asarray(q_xyzw, dtype=np.float64)).as_matrix()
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
    from ..objects.mesh_parts import collision_file, visual_file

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
    tc = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=_TABLE_HALF, physicsClientId=cid)
    tv = pb.createVisualShape(pb.GEOM_BOX, halfExtents=_TABLE_HALF,
                              rgbaColor=[*TABLE_RGB, 1.0], physicsClientId=cid)
    table = pb.createMultiBody(0, tc, tv, _TABLE_CENTRE, physicsClientId=cid)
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


def object_pose(scene: Scene) -> np.ndarray:
    """Return the (4, 4) ``world_from_object`` pose of the scene's object."""
    import pybullet as pb

    p, q = pb.getBasePositionAndOrientation(scene.body, physicsClientId=scene.client)
    return pose_from_pb(p, q)
