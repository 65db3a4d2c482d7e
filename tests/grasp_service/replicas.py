"""A ``fgrasp serve`` replica for the service tests, and the scene they send it.

Each replica runs as its own process group (``python -m grasp_service.service_commands
serve``) on a free loopback port and is stopped, with its worker processes, even when a
test fails.
"""

import json
import os
import signal
import subprocess
import sys
import threading

from tests.friction_model import friction_scenes
from tests.loopback import endpoint, free_port


class Replica:
    """One ``fgrasp serve`` process (its own process group) on a free loopback port."""

    def __init__(self, tmp_path, prefix, *, workers=2, data_dir=None, extra=(), connect=()):
        self.port = free_port()
        self.endpoint = endpoint(self.port)
        self.data_dir = str(data_dir or tmp_path / "data")
        cmd = [sys.executable, "-m", "grasp_service.service_commands", "serve",
               "--listen", self.endpoint, "--prefix", prefix, "--workers", str(workers),
               "--data-dir", self.data_dir, "--json", *extra]
        for c in connect:
            cmd += ["--connect", c]
        self.log = open(tmp_path / f"serve-{self.port}.log", "w")  # noqa: SIM115
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self.log, text=True,
                                     start_new_session=True)
        self.ready = self._read_event(90)
        assert self.ready["event"] == "ready", self.ready
        self.id = self.ready["replica"]

    def _read_event(self, timeout):
        box = []
        t = threading.Thread(target=lambda: box.append(self.proc.stdout.readline()), daemon=True)
        t.start()
        t.join(timeout)
        if not box or not box[0]:
            self.kill()
            raise RuntimeError(f"replica did not start; see {self.log.name}")
        return json.loads(box[0])

    def stop(self, timeout=15) -> int | None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        self._reap_group()
        self.log.close()
        return self.proc.returncode

    def kill(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(10)

    def _reap_group(self):
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # any worker left behind
        except ProcessLookupError:
            pass


def friction_scene(graspable: bool = False):
    """Return the friction_model tests' two-material scene as (cloud, trace).

    The scene's 16 x 12 x 6 cm box is wider than the Panda hand opens (8 cm) every
    way, so it has no grasps; ``graspable`` narrows it to 16 x 6 x 6 cm."""
    if not graspable:
        scene, trace, _ = friction_scenes.two_material_scene(seed=0)
        return scene.cloud, trace
    label_fn = friction_scenes.bands([0.02])
    scene = friction_scenes.box_scene(label_fn, [[0.9, 0.55, 0.1], [0.5, 0.1, 0.6]],
                                      [0.45, 0.9], size=(0.16, 0.06, 0.06), seed=0)
    trace = friction_scenes.stroke(scene, -0.07, 0.0, y=0.01, k=200, label_fn=label_fn,
                                   seed=1)
    return scene.cloud, trace
