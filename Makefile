# Two commands set everything up on a fresh machine: `make test` and `make quickstart`.
# A GPU user picks a CUDA build of torch with TORCH_SPEC / TORCH_PIP_ARGS (see README).
# ManiSkill/SAPIEN (and the Vulkan system packages) are an extra: `make setup MANISKILL=1`.
# `make test` turns it on so the ManiSkill tests run (TEST_MANISKILL=0 skips them).

VENV ?= .venv
PYTHON ?= python3
TORCH_SPEC ?= torch==2.13.0
TORCH_PIP_ARGS ?=
MANISKILL ?= 0
TEST_MANISKILL ?= 1
# processes that share the default suite (pytest-xdist): on 2 cores 2 run it in about 6 minutes
# instead of 9 one after the other; TEST_WORKERS=0 runs it in this process
TEST_WORKERS ?= 2
PY := $(VENV)/bin/python
MINCO := $(VENV)/bin/minco
export MUJOCO_GL ?= egl

ifeq ($(MANISKILL),1)
EXTRAS := test,ray,maniskill
SYSTEM_DEPS_ARGS := --maniskill
STAMP := $(VENV)/.minco-installed-maniskill
else
EXTRAS := test,ray
SYSTEM_DEPS_ARGS :=
STAMP := $(VENV)/.minco-installed
endif

.PHONY: setup test test-slow test-all quickstart learning-check learning-check-minco learning-check-dmc bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh $(SYSTEM_DEPS_ARGS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)" $(TORCH_PIP_ARGS)
	$(PY) -m pip install --quiet -e ".[$(EXTRAS)]" "$(TORCH_SPEC)" $(TORCH_PIP_ARGS)
	touch $(STAMP)

test:
	@$(MAKE) --no-print-directory setup MANISKILL=$(TEST_MANISKILL)
	$(PY) -m pytest -q -n $(TEST_WORKERS)

test-slow:
	@$(MAKE) --no-print-directory setup MANISKILL=$(TEST_MANISKILL)
	$(PY) -m pytest -q -m slow

test-all:
	@$(MAKE) --no-print-directory setup MANISKILL=$(TEST_MANISKILL)
	$(PY) -m pytest -q -m "slow or not slow"

quickstart: setup
	$(MINCO) run recipes/quickstart.yaml
	$(MINCO) table results/quickstart
	$(MINCO) plot results/quickstart --kind curves --out results/quickstart/plots

learning-check: setup
	$(PY) scripts/learning_check.py

# MInCo's paper schedule keeps beta near 1e-5 for this short a run: the script compresses it (TOY_METHOD_OVERRIDES)
learning-check-minco: setup
	$(PY) scripts/learning_check.py --method minco

# Issue 8's check: MInCo on Distracted DMC cartpole-balance, 45 minutes on 2 CPU cores, against a random
# policy (not in CI: too long). It does not pass yet: docs/learning-check-dmc.md
learning-check-dmc: setup
	$(PY) scripts/learning_check.py --check dmc

bench: setup
	$(MINCO) bench envs
	$(MINCO) bench loop
	$(MINCO) bench runner
	$(MINCO) bench trainer

clean:
	rm -rf $(VENV) .pytest_cache
