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

.PHONY: setup test test-slow test-all quickstart learning-check bench clean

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

bench: setup
	$(MINCO) bench envs
	$(MINCO) bench runner
	$(MINCO) bench trainer

clean:
	rm -rf $(VENV) .pytest_cache
