# The kit's commands. Each target creates .venv when it is absent, installs
# torch first, then the kit itself. A second run skips the install; changing
# pyproject.toml, TORCH_SPEC or TORCH_INDEX installs again.
#
# TORCH_SPEC defaults to torch==2.13.0 (on the course's machines a CPU build of
# it is on disk). Elsewhere pick yours, and for a CPU-only build from PyPI's
# torch index set TORCH_INDEX, e.g.
#   make test TORCH_SPEC="torch==2.5.1" TORCH_INDEX=https://download.pytorch.org/whl/cpu

PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
BIN := $(VENV)/bin
# the stamp's name records the install's inputs, so another torch reinstalls
STAMP := $(VENV)/.installed-$(shell printf '%s %s' '$(TORCH_SPEC)' '$(TORCH_INDEX)' | cksum | cut -d' ' -f1)
TORCH_PIP_ARGS := $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX),)
# Torch's OpenMP threads busy-wait; with processes side by side that stalls training.
export OMP_WAIT_POLICY ?= PASSIVE
export MPLBACKEND ?= Agg
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: demo test test-all test-browser bench notebooks install clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || { echo "creating $(VENV)"; $(PYTHON) -m venv $(VENV); }
	@echo "installing $(TORCH_SPEC) and course_il into $(VENV) (first run takes about a minute)"
	@$(BIN)/python -m pip install --quiet $(TORCH_PIP_ARGS) "$(TORCH_SPEC)" 2>&1 | grep -v "is ignored: it is neither" || true
	@$(BIN)/python -m pip install --quiet numpy 2>&1 | grep -v "is ignored: it is neither" || true
	@$(BIN)/python -c "import torch" || { echo "torch did not install: check TORCH_SPEC=$(TORCH_SPEC)"; exit 1; }
	@$(BIN)/python -m pip install --quiet -e '.[dev,instructor,minari,teleop]' 2>&1 | grep -v "is ignored: it is neither" || true
	@$(BIN)/python -c "import course_il, autograder, gymnasium, pymunk, nbgrader" || { echo "installing the kit failed: see pip's output above"; exit 1; }
	@rm -f $(VENV)/.installed-*
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/course-il reproduce

# two pytest workers (one per core, each test on one torch thread); the tests that share nbgrader course
# directories, and the grading tests that measure time, each run in one worker (tests/conftest.py)
PYTEST_WORKERS ?= 2

test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup tests

# make test plus the full corpus matrices (every hostile case on every exercise: about 10 more minutes)
test-all: $(STAMP)
	$(BIN)/python -m pytest -q -n $(PYTEST_WORKERS) --dist loadgroup --exhaustive tests

# notebook 08's teleoperation widget in JupyterLab, driven by Playwright in the system's Chromium
# (apt-get install -y chromium; Playwright's own browsers are never downloaded); skips, saying why, without it
test-browser: $(STAMP)
	@$(BIN)/python -m pip install --quiet -e '.[teleop,browser]' 2>&1 | grep -v "is ignored: it is neither" || true
	COURSE_IL_BROWSER=1 $(BIN)/python -m pytest -q -rs tests/browser

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

notebooks: $(STAMP)
	$(BIN)/course-il assign

clean:
	rm -rf $(VENV) results build *.egg-info
