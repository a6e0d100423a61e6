# One-command set-up on a fresh machine: `make demo` (main job) and `make test` (test suite).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.installed
export MUJOCO_GL ?= egl

.PHONY: install demo test test-fast test-slow lint-imports bench dry-run-calibration regenerate clean

$(STAMP): pyproject.toml
	@# Headless GL for MuJoCo's scene camera (EGL from Mesa); skipped when already present.
	@if ! ldconfig -p | grep -q libEGL_mesa; then \
	    (command -v apt-get >/dev/null && (apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri libosmesa6 >/dev/null)) \
	    || echo "warning: could not install Mesa EGL; scene-camera rendering will be unavailable"; fi
	@# Virtual X server and the X libraries GLFW loads, for the live viewer's window test (tests/test_viewer.py).
	@if ! command -v Xvfb >/dev/null; then \
	    (command -v apt-get >/dev/null && (apt-get update -qq && apt-get install -y -qq xvfb libglx-mesa0 libxrandr2 libxinerama1 libxcursor1 libxi6 libxkbcommon0 >/dev/null)) \
	    || echo "warning: could not install Xvfb; the viewer's window test will be skipped"; fi
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	@# torch first, pinned: the CPU build is on local disk; an unpinned torch pulls a CUDA build.
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e ".[rl,real,dev,video,viz,scale]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m tactilereflex_gym.cli demo

# Fast tier first (everything but the MuJoCo episodes), then the slow tier.
test: test-fast test-slow

test-fast: $(STAMP)
	$(PY) -m pytest -q -x -m "not slow" --durations=10

test-slow: $(STAMP)
	$(PY) -m pytest -q -x -m slow --durations=15

# After a change to the simulator or the sensor model: every shipped calibration, fingerprint,
# table, figure and clip, in dependency order (tools/regenerate.py --list; about 45 min).
regenerate: $(STAMP)
	$(PY) tools/regenerate.py

# Layer contracts (pyproject.toml [tool.importlinter]) on the package as a wheel installs it: the
# repository keeps wrappers/ and policies/ at its top level, so only the installed tree has the
# real package layout for import-linter to read.
LAYERS := build/layers
lint-imports: $(STAMP)
	rm -rf $(LAYERS) && $(PIP) install -q --no-deps --no-compile --target $(LAYERS) .
	cd $(LAYERS) && PYTHONPATH=. $(abspath $(VENV))/bin/lint-imports --no-cache $(CURDIR)/pyproject.toml

# The dry run's shipped calibration: the real-robot protocol (tactilereflex calibrate --real) on the
# simulated Piper at the dry run's 160x120 frames, holding at twice e_init as the simulated protocol
# holds the soft cup (~3 min; the production watchdog may stop it on a busy machine: run it again).
DRY_RUN_CALIBRATION := build/dry_run_calibration
dry-run-calibration: $(STAMP)
	$(PY) -m tactilereflex_gym.cli calibrate --real --dry-run --effort 2400 --out $(DRY_RUN_CALIBRATION)
	cp $(DRY_RUN_CALIBRATION)/params.json tactilereflex_gym/data/calibrated_dry_run_160x120.json

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
