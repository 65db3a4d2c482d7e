# Two commands do all the set-up on a fresh Debian machine with Python 3.11:
#   make demo   - set up, then run the main job end to end (loopback zenoh, pybullet, no hardware)
#   make test   - set up, then run the whole test suite
#   make fuzz   - every reader over >= 2,000 mutated inputs (about 2 min); prints the counts
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test fuzz setup syslibs browser lint bench clean

demo: setup
	$(VENV)/bin/fgrasp experiment paper --quick --force -o demo-out

# -n 2 --dist loadfile: the suite on both cores (pytest-xdist), each test file on one worker so
# a file's module fixtures (a service, a pybullet world, the README's run blocks) start once.
# --no-loadscope-reorder: the files go out longest first (tests/conftest.py), not re-sorted
# by their number of tests (xdist's default, which put the README test last).
# compileall first: where PYTHONDONTWRITEBYTECODE is set (as on the development machine)
# Python never caches the packages' bytecode, so each of the suite's fgrasp, service and
# worker processes would compile them again (~0.4 s of CPU a process); compileall writes it
# once (git ignores __pycache__).
test: setup browser
	$(VPY) -m compileall -q fgrasp_core friction_model meshing grasp_service robot_bridge fgrasp_app tests
	$(VPY) -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

# Hostile input: PLY, traces, object files and their meshes, grasp files, zenoh configs and
# service requests, each over FUZZ_N mutated inputs; exits 1 on any crash or hang (> 5 s).
FUZZ_N ?= 2000
fuzz: setup
	nice -n 10 $(VPY) -m tests.fuzz.run --per-reader $(FUZZ_N)

setup: syslibs $(STAMP)

# open3d's binary links libusb-1.0; Debian ships it as libusb-1.0-0.
syslibs:
	@if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then \
	  echo "installing Debian package libusb-1.0-0 (open3d needs it)" >&2; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq libusb-1.0-0; \
	fi

# The report test renders report.html in headless Chromium (Debian's package).
browser:
	@if ! command -v chromium >/dev/null 2>&1; then \
	  echo "installing Debian package chromium (the report rendering test needs it)" >&2; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium; \
	fi

$(VPY):
	$(PYTHON) -m venv $(VENV)

# uv installs the same packages as pip in a third of the time (a fresh venv on this 2-core
# machine: pip 102 s with a warm pip cache, uv 37 s with an empty uv cache, downloads
# included), so `make test` from a fresh clone spends its time on the tests. It still
# compiles the libraries' bytecode (--compile-bytecode, in parallel): with PYTHONDONTWRITEBYTECODE
# set, every later process would compile what it imports from source (numpy, scipy,
# trimesh, matplotlib, zenoh, open3d, pybullet: 8 s of CPU instead of 3 s). --native-tls: the
# system's certificates, as pip uses them. Where uv cannot be had or fails, pip does the install.
$(STAMP): pyproject.toml | $(VPY)
	($(VPY) -m pip install -q uv && $(VENV)/bin/uv pip install -q --native-tls \
	  --python $(VPY) --compile-bytecode -e '.[dev]') || $(VPY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

lint: setup
	$(VENV)/bin/ruff check .

bench: setup
	for b in benchmarks/bench_*.py; do $(VPY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
