# Two commands set everything up on a fresh machine: `make test` and `make quickstart`.
# A GPU user picks a CUDA build of torch with TORCH_SPEC / TORCH_PIP_ARGS (see README).

VENV ?= .venv
PYTHON ?= python3
TORCH_SPEC ?= torch==2.13.0
TORCH_PIP_ARGS ?=
PY := $(VENV)/bin/python
MINCO := $(VENV)/bin/minco
STAMP := $(VENV)/.minco-installed
export MUJOCO_GL ?= egl

.PHONY: setup test test-slow test-all quickstart learning-check learning-check-minco bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/install-system-deps.sh
	bash scripts/install-system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet "$(TORCH_SPEC)" $(TORCH_PIP_ARGS)
	$(PY) -m pip install --quiet -e ".[test,ray]" "$(TORCH_SPEC)" $(TORCH_PIP_ARGS)
	touch $(STAMP)

test: setup
	$(PY) -m pytest -q

test-slow: setup
	$(PY) -m pytest -q -m slow

test-all: setup
	$(PY) -m pytest -q -m "slow or not slow"

quickstart: setup
	$(MINCO) run recipes/quickstart.yaml
	$(MINCO) table results/quickstart
	$(MINCO) plot results/quickstart --kind curves --out results/quickstart/plots

learning-check: setup
	$(PY) scripts/learning_check.py

# MInCo's paper schedule keeps beta near 1e-5 for this short a run: compress it (and skip the probe)
learning-check-minco: setup
	$(PY) scripts/learning_check.py --method minco --set kl.a=8e-4 --set kl.b=4 --set kl.c=0.1 \
		--set loss.probe_decoder=false --set schedule.total_env_steps=20000

bench: setup
	$(MINCO) bench envs
	$(MINCO) bench runner
	$(MINCO) bench trainer

clean:
	rm -rf $(VENV) .pytest_cache
