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

# Bytecode caches on for everything make runs, even where the environment turns them off
# (PYTHONDONTWRITEBYTECODE=1, as on this machine): pip is installed --no-compile, so without them each
# pip run compiled pip (and the editable build's setuptools, in each of its hook processes) from
# source again; without them pytest rewrote every test module in every worker (about 4 s of CPU
# each) and every command recompiled what it imports.
export PYTHONDONTWRITEBYTECODE :=

.PHONY: demo test install bench clean
# A recipe that fails leaves no target behind (a venv without pip, a stamp), so the next run redoes it.
.DELETE_ON_ERROR:

PIP_INSTALL := $(BIN)/python -m pip install --quiet --disable-pip-version-check --no-compile
# pyproject.toml's dependencies as it pins them (one list of versions), one per line: `only NAMES`
# or `except NAMES` of the project's own, `extra GROUP` for an optional group.
DEPS := $(BIN)/python -c 'import re, sys, tomllib; p = tomllib.load(open("pyproject.toml", "rb"))["project"]; mode, *names = sys.argv[1:]; deps = p["optional-dependencies"][names[0]] if mode == "extra" else [d for d in p["dependencies"] if (re.match(r"[A-Za-z0-9_.-]+", d)[0].lower() in names) == (mode == "only")]; print(*deps, sep="\n")'
KERNEL_DEPS := numpy scipy numba
# One part of the demo's warm-up (lab.commands.demo.WARM_UP_PARTS), compiled in its own process.
WARM = PYTHONPATH=. $(BIN)/python -c 'from lab.commands.demo import warm_up; warm_up("$(1)")'
# With --no-compile and an environment that sets PYTHONDONTWRITEBYTECODE=1, nothing would ever write
# the bytecode of what our commands import: every companion and emulator start then compiled ~530
# modules (numba, pymavlink's 2.2 MB dialect, ...) from source, 4.5 s of CPU and a 219 MB peak per
# emulator start instead of 2.5 s and 174 MB on this machine. The warm-up and these imports write it.
BYTECODE := import companion.runtime, companion.cli, sitl.server, sitl.__main__

# The venv gets the interpreter's own bundled pip wheel (the one `python -m venv` installs), put in by
# the interpreter's pip without byte-compiling it: 3 s here, where `python -m venv` took 9 s (its
# ensurepip byte-compiles pip and setuptools; nothing here needs setuptools in the venv, which
# Python 3.12's venvs leave out too). Where the interpreter has no pip >= 22.3 (`--python`) or no
# bundled wheel, ensurepip as usual.
ENSUREPIP_WHEELS := $(PYTHON) -c 'import ensurepip, os; print(os.path.join(os.path.dirname(ensurepip.__file__), "_bundled"))'
# The interpreter must be new enough for pyproject.toml's requires-python (read without tomllib,
# which older Pythons lack): one clear line instead of a traceback from the first tomllib call.
PYTHON_CHECK := import re, sys; need = tuple(map(int, re.search(r"requires-python\D*(\d+)\.(\d+)", open("pyproject.toml").read()).groups())); sys.version_info[:2] >= need or sys.exit("make: $(PYTHON) is Python %d.%d; uw-companion needs %d.%d or newer: make PYTHON=python%d.%d ..." % (*sys.version_info[:2], *need, *need))
$(BIN)/python:
	@$(PYTHON) -c '$(PYTHON_CHECK)'
	$(PYTHON) -m venv --without-pip $(VENV)
	@$(PYTHON) -m pip --python $(BIN)/python install --quiet --disable-pip-version-check --no-compile --no-index \
		--find-links "$$($(ENSUREPIP_WHEELS))" pip 2>/dev/null || $(BIN)/python -m ensurepip --default-pip

# pip keeps one core busy at most, so the set-up runs side by side what does not depend on each
# other: the project's editable install (--no-deps: its build needs none of them) beside numpy and
# numba (installed together: numba decides numpy's version; scipy is resolved after and keeps it);
# then the kernels compile (about 26 s of CPU here, cached by numba beside the sources) in three
# processes, the warm-up's parts, while pip installs scipy and the other dependencies: the
# autopilot's controllers as soon as numpy and numba are in (they need nothing else), the planner
# and the physics once scipy is. The same compile and cache a first demo would make (and the
# bytecode of what it imports); the stamp waits for it, so the demo only loads. A failure stops
# the rest.
$(DEMO_STAMP): pyproject.toml setup.py | $(BIN)/python
	@$(PIP_INSTALL) --no-deps -e . & e=$$!; \
	$(PIP_INSTALL) $$($(DEPS) only numpy numba); rc=$$?; \
	wait $$e || rc=$$?; [ $$rc = 0 ] || exit $$rc; \
	$(call WARM,controllers) & c=$$!; p=; s=; \
	$(PIP_INSTALL) $$($(DEPS) only scipy) && { \
		$(call WARM,planner) & p=$$!; $(call WARM,physics) & s=$$!; \
		$(PIP_INSTALL) $$($(DEPS) except $(KERNEL_DEPS)); }; rc=$$?; \
	[ $$rc = 0 ] || kill $$c $$p $$s 2>/dev/null; wait; exit $$rc
	@touch $@

# The test extras on top of the demo's set-up, by name (the editable install is in already), through a
# file: a pipe would hide a failure of the first command.
$(TEST_STAMP): $(DEMO_STAMP)
	$(DEPS) extra test > $(VENV)/test-requirements.txt
	$(PIP_INSTALL) -r $(VENV)/test-requirements.txt
	$(BIN)/python -c "$(BYTECODE)"
	@touch $@

install: $(TEST_STAMP)

demo: $(DEMO_STAMP)
	$(BIN)/companion demo

test: $(TEST_STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) $(PYTEST_ARGS)

# Bytecode on (above), as for the tests: the emulator's start-up and peak memory are part of the figures.
bench: $(TEST_STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	$(BIN)/companion bench planning --runs 30 --movingai-runs 10
	$(BIN)/companion bench sitl
	$(BIN)/companion bench link
	$(BIN)/companion bench recording
	$(BIN)/companion bench control

clean:
	rm -rf $(VENV) out .pytest_cache
