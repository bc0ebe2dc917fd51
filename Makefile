# The README's two commands, `make demo` and `make test`: each sets up .venv when it is missing or
# older than pyproject.toml. tools/install.py installs with uv (parallel, cached) and pip's own
# configuration, or with pip where uv cannot be had; then the kernels compile once.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
INSTALL := $(PYTHON) tools/install.py $(VENV)
WARM_UP := $(BIN)/python -m lab.warm_up
# Most tests wait on emulator processes and sockets: three workers keep two cores busy. The suite
# includes ruff and mypy (tests/test_static_checks.py).
TEST_WORKERS ?= 3
PYTEST_ARGS ?=
# What the commands import (and pytest's rewritten tests) keep their bytecode, even where the environment says not to.
export PYTHONDONTWRITEBYTECODE :=

.PHONY: demo test install bench clean
.DELETE_ON_ERROR:
$(VENV)/.demo: pyproject.toml setup.py
	@$(INSTALL) -e .
	@echo "set-up: compiling the kernels ($(WARM_UP))" && $(WARM_UP)
	@touch $@

$(VENV)/.test: pyproject.toml setup.py
	@$(INSTALL) -e '.[test]'
	@$(WARM_UP)
	@touch $@

demo: $(VENV)/.demo
	$(BIN)/companion demo
install: $(VENV)/.test
test: $(VENV)/.test
	$(BIN)/python -m pytest -n $(TEST_WORKERS) $(PYTEST_ARGS)

bench: $(VENV)/.test
	@$(INSTALL) -e '.[test,bench]'
	for b in "planning --runs 30 --movingai-runs 10" sitl link recording control; do $(BIN)/companion bench $$b || exit; done

clean:
	rm -rf $(VENV) out .pytest_cache .mypy_cache .ruff_cache
