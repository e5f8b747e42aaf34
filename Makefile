# The kit's commands. Each target creates .venv when it is absent and installs
# torch first (CPU build by default: override TORCH_SPEC elsewhere, e.g.
# `make test TORCH_SPEC="torch==2.5.1"`), then the kit itself. A second run
# skips what is already installed (the stamp file records the inputs).

PYTHON ?= python3
VENV ?= .venv
TORCH_SPEC ?= torch==2.13.0
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Torch's OpenMP threads busy-wait; with processes side by side that stalls training.
export OMP_WAIT_POLICY ?= PASSIVE
export MPLBACKEND ?= Agg
export PIP_DISABLE_PIP_VERSION_CHECK := 1

.PHONY: demo test bench notebooks install clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || { echo "creating $(VENV)"; $(PYTHON) -m venv $(VENV); }
	@echo "installing $(TORCH_SPEC) and course_il into $(VENV) (first run takes about a minute)"
	@$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)" numpy 2>&1 | grep -v "is ignored: it is neither" || true
	@$(BIN)/python -c "import torch" || { echo "torch did not install: check TORCH_SPEC=$(TORCH_SPEC)"; exit 1; }
	@$(BIN)/python -m pip install --quiet -e '.[dev]' 2>&1 | grep -v "is ignored: it is neither" || true
	@$(BIN)/python -c "import course_il, gymnasium, pymunk, nbgrader" || { echo "installing the kit failed: see pip's output above"; exit 1; }
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/course-il reproduce

test: $(STAMP)
	$(BIN)/python -m pytest -q tests

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

notebooks: $(STAMP)
	$(BIN)/course-il assign

clean:
	rm -rf $(VENV) results build *.egg-info
