"""The pybullet backend: RobotBackend on a headless simulated Panda, camera and object.

Deterministic for a seed: the same seed and the same calls give bit-identical
clouds, traces and trial results (pybullet is deterministic for the same call
sequence; all noise comes from one numpy Generator per seed). Every trial
starts from a freshly built world with the object at rest, so trials are
independent of each other. Two pybullet clients are held (the world and a
kinematics-only twin for IK); :meth:`close` releases both, and so does every
error path of the constructor.
"""

from __future__ import annotations

import numpy as np

from fgrasp_core.checks import check_pose
from friction_model.haptics import HapticTrace
from friction_model.pointcloud import PointCloud
from grasp_service.grasp import Grasp
from grasp_service.gripper import PANDA_MAX_WIDTH

from ..backend import DEFAULT_GRASP_FORCE, DEFAULT_NORMAL_FORCE, RobotBackend, TrialResult
from ..objects.library import load_object
from ..objects.types import ObjectSpec
from .camera import KINECT, Intrinsics
from .camera import capture as _capture
from .execution import TrialParams, check_grasp_force, run_trial
from .exploration import ExploreParams, run_stroke
from .panda import HOME_Q, Panda
from .scene import TIME_STEP, Scene, build_scene, camera_target, object_pose

__all__ = ["PybulletBackend"]


class PybulletBackend(RobotBackend):
    """A simulated Panda with a Kinect-like camera, a wrist F/T sensor and one object.

    Parameters
    ----------
    object_name_or_spec : str, path or ObjectSpec
        A library object name (``fgrasp objects`` lists them), a JSON file or a spec.
    seed : int
        Seeds the sensor noise (depth, force); same seed + same calls = same results.
    world_from_object : (4, 4), optional
        Start pose of the object; the library's rest pose when omitted.
    intrinsics : Intrinsics
        Camera model (default: Kinect v1 at 640x480).
    trial_params, explore_params : optional
        Settings of the rotate-and-hold test and of the stroke.

    Attributes
    ----------
    pressed_parts : list of (k,) int64
        For each stroke made, the part the hand pressed most at each of its samples
        (-1: none), from pybullet's contacts: ground truth for scoring only.
    """

    def __init__(self, object_name_or_spec: str | ObjectSpec, *, seed: int = 0,
                 world_from_object: np.ndarray | None = None,
                 intrinsics: Intrinsics = KINECT, trial_params: TrialParams | None = None,
                 explore_params: ExploreParams | None = None):
        self.spec = load_object(object_name_or_spec)
        self.intrinsics = intrinsics
        self.trial_params = trial_params or TrialParams()
        self.explore_params = explore_params or ExploreParams()
        self._start_pose = (self.spec.world_from_object() if world_from_object is None
                            else check_pose(world_from_object, "world_from_object"))
        self._cid: int | None = None
        self._dirty = True
        self._snapshot: int | None = None
        self.pressed_parts: list[np.ndarray] = []
        self._ik_cid: int | None = None
        import pybullet as pb
        import pybullet_data

        self._pb = pb
        try:
            self._cid = pb.connect(pb.DIRECT)
            self._ik_cid = pb.connect(pb.DIRECT)
            pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._ik_cid)
            self._twin = pb.loadURDF("franka_panda/panda.urdf", [0, 0, 0], [0, 0, 0, 1],
                                     useFixedBase=True, physicsClientId=self._ik_cid)
            self.reset(seed)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------------ state
    @property
    def connected(self) -> bool:
        """True while the pybullet clients are open."""
        return self._cid is not None

    @property
    def scene(self) -> Scene:
        """The current world's handles."""
        self._require()
        return self._scene

    @property
    def panda(self) -> Panda:
        """The simulated arm."""
        self._require()
        return self._panda

    def _require(self) -> None:
        if self._cid is None:
            raise RuntimeError("PybulletBackend is closed")

    def _fresh(self) -> None:
        self._require()
        if self._dirty:
            self._build()

    def _build(self) -> None:
        self._scene = build_scene(self.spec, self._start_pose, client=self._cid, home_q=HOME_Q)
        self._start_motors()
        # let the object settle on the table
        self._panda.step(int(round(0.2 / TIME_STEP)))
        self._snapshot = (self._pb.saveState(physicsClientId=self._cid)
                          if self.trial_params.reuse_world else None)
        self._dirty = False

    def _start_motors(self) -> None:
        self._panda = Panda(self._scene, self._ik_cid, twin=self._twin)
        self._panda.command(HOME_Q)
        self._panda.hold_fingers(PANDA_MAX_WIDTH)

    def _restore(self) -> None:
        """Return the world to the settled state :meth:`_build` saved (a trial's start)."""
        self._pb.restoreState(stateId=self._snapshot, physicsClientId=self._cid)
        self._start_motors()
        self._dirty = False

    def reset(self, seed: int | None = None) -> None:
        """Rebuild the world: arm at home, object at its start pose; reseed the noise.

        With ``trial_params.reuse_world`` the rebuild waits for the next call:
        a trial then restores the snapshot of the settled world taken after the
        last full build, anything else builds afresh."""
        self._require()
        if seed is not None:
            self.seed = int(seed)
            self.rng = np.random.default_rng(self.seed)
        if self.trial_params.reuse_world and getattr(self, "_snapshot", None) is not None:
            self._dirty = True
            return
        self._build()

    def camera_poses(self, views: int = 3) -> list[np.ndarray]:
        """Return the (4, 4) ``world_from_camera`` poses (OpenCV axes) :meth:`capture` uses
        (aimed at the workspace, :func:`robot_bridge.sim.scene.camera_target`)."""
        from .camera import camera_poses

        return camera_poses(camera_target(), int(views))

    def object_pose(self) -> np.ndarray:
        """Return the (4, 4) ``world_from_object`` pose of the object now."""
        self._fresh()
        return object_pose(self.scene)

    # ------------------------------------------------------------------ the three jobs
    def capture(self, views: int = 3) -> PointCloud:
        """Return the merged cloud of ``views`` known viewpoints (base frame, RGB in [0, 1]).

        Aimed at and cropped to the workspace box (never the object's pose); the
        cloud carries ``extra["view"]`` only, no ground truth.
        """
        self._fresh()
        return _capture(self.scene, views, self.rng, K=self.intrinsics)

    def explore(self, start: np.ndarray, end: np.ndarray, *,
                normal_force: float = DEFAULT_NORMAL_FORCE,
                press_direction: np.ndarray | None = None) -> HapticTrace:
        """Slide the closed fingertips from ``start`` to ``end`` (base frame, m) pressing
        along ``press_direction`` (default straight down); return the trace.

        ``f_n`` / ``f_t`` are split about the commanded press direction, not the
        object's face normal. The arm returns home afterwards, the object held
        still until then. A path that misses the object, a press direction along
        the path, a force outside [0.5, 15] N or a path out of reach raises
        InputError (the world is rebuilt so the backend stays usable).

        Each stroke made appends to :attr:`pressed_parts` the (k,) part the hand
        pressed most at each sample (-1: none): the simulator's ground truth, for
        scoring a study only (a real robot has none; the trace does not carry it).
        """
        self._fresh()
        panda = self.panda
        pressed: list[int] = []
        try:
            trace = run_stroke(panda, self.scene, start, end, normal_force=normal_force,
                               rng=self.rng, params=self.explore_params,
                               press_direction=press_direction, pressed=pressed)
        except BaseException:
            self._build()
            raise
        self.pressed_parts.append(np.asarray(pressed, np.int64))
        return trace

    def execute(self, grasp: Grasp, *, grasp_force: float = DEFAULT_GRASP_FORCE) -> TrialResult:
        """Run the rotate-and-hold test on ``grasp`` (world-frame pose) from a fresh world."""
        check_grasp_force(grasp_force)
        self._require()
        if self._dirty:
            if self.trial_params.reuse_world and getattr(self, "_snapshot", None) is not None:
                self._restore()
            else:
                self._build()
        self._dirty = True  # the next call starts from a fresh world
        return run_trial(self.panda, self.scene, grasp, grasp_force=grasp_force,
                         params=self.trial_params)

    def close(self) -> None:
        """Disconnect both pybullet clients; safe to call twice."""
        pb = getattr(self, "_pb", None)
        for name in ("_cid", "_ik_cid"):
            cid = getattr(self, name, None)
            if cid is not None and pb is not None:
                try:
                    pb.disconnect(physicsClientId=cid)
                except pb.error:
                    pass
            setattr(self, name, None)

    def __del__(self):
        self.close()
