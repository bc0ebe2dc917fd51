# The two commands of the README: `make demo` and `make test`. Both set up .venv when missing;
# the demo installs only the project's own dependencies, the tests add the test extras.
# --no-compile: byte-compiling every installed module (scipy, matplotlib...) cost most of the install
# time; Python compiles the modules a command imports on first use instead.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
DEMO_STAMP := $(VENV)/.demo-stamp
TEST_STAMP := $(VENV)/.test-stamp
PYTEST_ARGS ?=
# Three test processes on two cores: most tests wait on emulator processes and sockets, so the
# cores stay busy while one test waits. Four are faster on a quiet machine, but on a loaded one the
# real-process link-cut tests (wall-clock paced at 5x) then miss their timing.
TEST_WORKERS ?= 3

.PHONY: demo test install bench clean
# A recipe that fails leaves no target behind (a venv without pip, a stamp), so the next run redoes it.
.DELETE_ON_ERROR:

PIP_INSTALL := $(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile
# The named dependencies as pyproject.toml pins them (one list of versions).
DEPS_OF := $(BIN)/python -c 'import re, sys, tomllib; deps = tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]; print(*(d for d in deps if re.match(r"[A-Za-z0-9_.-]+", d)[0].lower() in sys.argv[1:]))'
# What the numba kernels need to compile (scipy: the emulator's world, and numba imports it).
KERNEL_DEPS := numpy scipy numba
WARM_UP := from companion.commands.demo import warm_up; warm_up()
# With --no-compile and an environment that sets PYTHONDONTWRITEBYTECODE=1, nothing would ever write
# the bytecode of what our commands import: every companion and emulator start then compiled ~530
# modules (numba, pymavlink's 2.2 MB dialect, ...) from source, 4.5 s of CPU and a 219 MB peak per
# emulator start instead of 2.5 s and 174 MB on this machine. The warm-up and these imports write it.
BYTECODE := $(WARM_UP); import companion.runtime, companion.cli, sitl.server, sitl.__main__

# The venv gets the interpreter's own bundled pip wheel (the one `python -m venv` installs), put in by
# the interpreter's pip without byte-compiling it: 3 s here, where `python -m venv` took 9 s (its
# ensurepip byte-compiles pip and setuptools; nothing here needs setuptools in the venv, which
# Python 3.12's venvs leave out too). Where the interpreter has no pip >= 22.3 (`--python`) or no
# bundled wheel, ensurepip as usual.
ENSUREPIP_WHEELS := $(PYTHON) -c 'import ensurepip, os; print(os.path.join(os.path.dirname(ensurepip.__file__), "_bundled"))'
$(BIN)/python:
	$(PYTHON) -m venv --without-pip $(VENV)
	@$(PYTHON) -m pip --python $(BIN)/python install --quiet --disable-pip-version-check --no-compile --no-index \
		--find-links "$$($(ENSUREPIP_WHEELS))" pip 2>/dev/null || $(BIN)/python -m ensurepip --default-pip

# A first run compiles the planner's and the emulator's numba kernels (6-9 s of CPU; numba caches
# them beside the sources, each file written whole). pip keeps one core busy at most, so the
# kernels' packages go in first and the kernels compile on spare CPU (nice 19) while pip installs
# the rest: the same compile, the same cache (and the bytecode of the modules it imports, which the
# demo imports too). It only ever uses what is idle: whatever it has not finished when pip ends is
# stopped, and the first run compiles that part, as without it (on a busy machine, all of it).
$(DEMO_STAMP): pyproject.toml setup.py | $(BIN)/python
	$(PIP_INSTALL) $$($(DEPS_OF) $(KERNEL_DEPS))
	@PYTHONDONTWRITEBYTECODE= PYTHONPATH=. nice -n 19 $(BIN)/python -c "$(WARM_UP)" & \
	warm=$$!; $(PIP_INSTALL) -e .; rc=$$?; \
	kill $$warm 2>/dev/null; wait $$warm 2>/dev/null; \
	exit $$rc
	@touch $@

$(TEST_STAMP): pyproject.toml setup.py | $(BIN)/python
	$(PIP_INSTALL) -e '.[test]'
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -c "$(BYTECODE)"
	@touch $@ $(DEMO_STAMP)

install: $(TEST_STAMP)

# Bytecode caches on, as for the tests (below): the second run then starts faster.
demo: $(DEMO_STAMP)
	PYTHONDONTWRITEBYTECODE= $(BIN)/companion demo

# Bytecode caches on for the tests even where the environment turns them off
# (PYTHONDONTWRITEBYTECODE=1): without them pytest rewrites every test module again in every worker
# (about 4 s of CPU each) and every emulator child recompiles the project (0.1 s each, ~150 of them).
test: $(TEST_STAMP)
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n $(TEST_WORKERS) $(PYTEST_ARGS)

# Bytecode on, as for the tests: the emulator's start-up and peak memory are part of the figures.
bench: export PYTHONDONTWRITEBYTECODE =
bench: $(TEST_STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/companion bench planning --runs 30 --movingai-runs 10
	$(BIN)/companion bench sitl
	$(BIN)/companion bench link
	$(BIN)/companion bench recording
	$(BIN)/companion bench control

clean:
	rm -rf $(VENV) out .pytest_cache
