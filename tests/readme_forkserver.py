"""A fork server for the README tests (:mod:`tests.readme_blocks`): one Python process that
has imported the libraries every ``fgrasp`` command loads (numpy, scipy, trimesh and the
fgrasp packages on top of them), then forks a child per README command. Each command still
runs in a process of its own (its own working folder, environment, stdout and stderr, exit
status), as ``.venv/bin/fgrasp`` would run it, but without paying the ~0.5-1 s of CPU its
imports cost in a fresh interpreter; the README has some thirty such commands.

Nothing is preloaded that prints on import or runs threads of its own a fork would lose:
pybullet (it prints its build time on stdout, which a ``> file`` redirect would then miss)
and zenoh (its runtime) load in the child, as in a fresh process (OpenBLAS re-makes its
thread pool after a fork itself). The ReadmeRunner still runs the first ``fgrasp``
command of each README run and every background one through bash and the console script.

Protocol (one JSON document a line): the parent writes ``{"argv", "stdout", "stderr"}``
(the two paths are files the child writes), the server
answers ``{"pid"}`` once it has forked and ``{"status"}`` when the child has ended
(``-N`` for a child killed by signal N, as :mod:`subprocess` reports it). ``argv[0]`` is
``fgrasp``; the README's ``python`` blocks run as scripts of their own (``python FILE``).
"""

from __future__ import annotations

import atexit
import importlib
import json
import os
import sys
import traceback

#: Imported once by the server: what every ``fgrasp`` command loads, nothing that prints on
#: import or runs a runtime of its own (checked in :func:`serve`).
PRELOAD = ("numpy", "scipy.spatial", "scipy.optimize", "trimesh", "fgrasp_app.cli",
           "meshing.friction_mesh", "friction_model.commands", "robot_bridge.objects.library")
#: Modules the server must not have loaded before it forks (see the module docstring).
NOT_PRELOADED = ("pybullet", "zenoh")


def _exit_status(code) -> int:
    """The process exit status ``sys.exit(code)`` gives."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code & 0xFF
    print(code, file=sys.stderr)
    return 1


def _child(request: dict) -> None:
    """Run one command in this forked child; never returns."""
    status = 1
    try:
        null = os.open(os.devnull, os.O_RDONLY)
        out = os.open(request["stdout"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        err = os.open(request["stderr"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        for fd, target in ((null, 0), (out, 1), (err, 2)):
            os.dup2(fd, target)
            os.close(fd)
        sys.argv = ["fgrasp", *request["argv"][1:]]
        try:
            from fgrasp_app.cli import main

            status = _exit_status(main())
        except SystemExit as exc:
            status = _exit_status(exc.code)
        except BaseException:
            traceback.print_exc()
            status = 1
        atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(status)


def serve() -> None:
    """Preload, then answer requests on stdin until it closes."""
    replies = os.fdopen(os.dup(1), "w")
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)                      # a preloaded module's print goes nowhere
    for name in PRELOAD:
        importlib.import_module(name)
    loaded = [m for m in NOT_PRELOADED if m in sys.modules]
    assert not loaded, f"the fork server must not preload {loaded}"
    for line in sys.stdin:
        request = json.loads(line)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:
            replies.close()
            _child(request)
        replies.write(json.dumps({"pid": pid}) + "\n")
        replies.flush()
        _, wait_status = os.waitpid(pid, 0)
        status = (os.WEXITSTATUS(wait_status) if os.WIFEXITED(wait_status)
                  else -os.WTERMSIG(wait_status))
        replies.write(json.dumps({"status": status}) + "\n")
        replies.flush()


if __name__ == "__main__":
    serve()
