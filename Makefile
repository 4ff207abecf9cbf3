# Two commands set the project up from scratch: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# Small matrices everywhere: BLAS threads only cost time.
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1

.PHONY: demo test bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# Editable install: Python source edits need no reinstall; the stamp re-runs pip when the
# project's metadata or the compiled core (CMakeLists.txt, src/native/) changes. pip builds the
# core with scikit-build-core in build/ (incremental: only changed files are recompiled).
NATIVE_SOURCES := CMakeLists.txt $(wildcard cmake/*.cmake src/native/*.cpp src/native/*.hpp src/native/*.h)
# The build requirements go into the venv and pip builds without isolation: an isolated build
# environment has a new temporary path every time, which changes every include path and so
# recompiled the whole core on every install.
BUILD_REQUIRES := import subprocess, sys, tomllib; subprocess.check_call([sys.executable, "-m", "pip", "install", "--quiet", *tomllib.load(open("pyproject.toml", "rb"))["build-system"]["requires"]])
$(STAMP): pyproject.toml $(NATIVE_SOURCES) | $(PY)
	$(PY) -c '$(BUILD_REQUIRES)'
	$(PY) -m pip install --quiet --no-build-isolation -e ".[test,franka,egm,sim-robots,pendant,cluster]"
	touch $(STAMP)

# The pendant's browser tests drive Debian's chromium through Playwright (which cannot
# download its own browsers here); CI runs as root, so apt-get installs it when missing.
CHROMIUM := /usr/bin/chromium
$(CHROMIUM):
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null

demo: $(STAMP)
	$(VENV)/bin/leadthrough demo --out out/demo

# Two parts (tests/conftest.py): the bulk on two workers, then the modules that keep time with
# the wall clock alone; both always run, and the target fails if either failed.
TEST_ENV := LEADTHROUGH_BROWSER_TESTS=required LEADTHROUGH_RAY_TESTS=required
test: $(STAMP) $(CHROMIUM)
	$(VENV)/bin/lint-imports
	$(TEST_ENV) $(PY) -m pytest -n 2 --dist loadfile -m "not serial" --durations=15; bulk=$$?; \
	$(TEST_ENV) $(PY) -m pytest -m serial --durations=10; serial=$$?; \
	test $$bulk -eq 0 -a $$serial -eq 0

# Measures only (no pass/fail); writes bench/results.json, bench/README.md, bench/profile.txt.
# casadi (qpOASES) and what bench/native builds with come from the `bench` extra, installed on first use.
bench: $(STAMP)
	$(PY) -c "import casadi, nanobind, importlib.metadata as m; m.version('cmeel-qpoases')" 2>/dev/null \
		|| $(PY) -m pip install --quiet --no-build-isolation -e ".[test,bench]"
	$(PY) bench/run.py --out bench

clean:
	rm -rf $(VENV) out build src/*.egg-info
