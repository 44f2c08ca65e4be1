# hyperjax: every target sets itself up (creates .venv and installs on first use).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
# `make run` alone: the paper's method (VariBAD + hypernetwork, Bias-HyperInit) at a budget of a few
# minutes on 2 cores; `make run EXP=name` runs that experiment at its own budget
ifeq ($(origin EXP),undefined)
EXP    := grid_bias
FRAMES ?= 2e6
endif
SEEDS  ?= 1
FRAMES ?=
OUT    ?=
SET    ?=

RUN_ARGS := --seeds $(SEEDS) $(if $(FRAMES),--frames $(FRAMES)) $(if $(OUT),--out $(OUT)) $(if $(SET),--set $(SET))

.PHONY: help install metaworld run list report test test-all notebook notebook-check bench bench-gpu lint clean

help:
	@echo "make run [EXP=name] [SEEDS=n] [FRAMES=n] [OUT=dir] [SET=\"k=v ...\"]  train an experiment"
	@echo "         (default: EXP=grid_bias FRAMES=2e6, the paper's method in a few minutes)"
	@echo "make metaworld  install native Meta-World (optional; envs/metaworld/ and its tests use it)"
	@echo "make list | test | test-all | notebook [NOTEBOOK_RUN=dir] | notebook-check | bench | bench-gpu | lint | clean"

$(BIN)/hyperjax: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	@touch $@

install: $(BIN)/hyperjax

# Native Meta-World, the reference of envs/metaworld/ (tests skip without it): its pure deps through
# the `metaworld` extra, then metaworld itself with --no-deps (it pins mujoco==3.3.0, which would
# replace this project's MuJoCo 4; envs/metaworld/native.py shims the two incompatibilities)
METAWORLD_VERSION ?= 3.1.1
metaworld: install
	$(BIN)/pip install -q -e ".[dev,metaworld]"
	$(BIN)/pip install -q --no-deps "metaworld==$(METAWORLD_VERSION)"
	$(BIN)/python -c "from hyperjax_envs.metaworld import native; native.apply_compat(); import metaworld"

run: install
	$(BIN)/hyperjax run $(EXP) $(RUN_ARGS)

list: install
	@$(BIN)/hyperjax list

RUNS ?= runs
REPORT ?= results/report
report: install
	$(BIN)/hyperjax report $(RUNS) --out $(REPORT)

# the suite CI runs (within its time budget on 2 cores); test-all adds the `slow` ones (learning runs, long
# physics checks, the reference MuJoCo models' compile-heavy cases). TEST_WORKERS processes (pytest-xdist) take
# whole test files, so a file's module fixtures and compiled steps are built once per file; TEST_WORKERS=0 runs
# the suite in this process.
TEST_WORKERS ?= 2
TEST_ARGS := $(if $(filter-out 0,$(TEST_WORKERS)),-n $(TEST_WORKERS) --dist loadfile)
test: install
	$(BIN)/python -m pytest -q -m "not slow" --durations=15 $(TEST_ARGS)

test-all: install
	$(BIN)/python -m pytest -q $(TEST_ARGS)

# The analysis notebook on a run directory (trained first if missing: grid_bias, one seed, 4e6 frames: 7-12 min on 2 cores)
NOTEBOOK_RUN ?= runs/grid_bias
NOTEBOOK_EXP ?= grid_bias
notebook: install $(NOTEBOOK_RUN)/summary.json
	@$(BIN)/python -c "import jupyterlab" 2>/dev/null || $(BIN)/pip install -q -e ".[dev,notebook]"
	HYPERJAX_RUN=$(abspath $(NOTEBOOK_RUN)) $(BIN)/jupyter lab notebooks/analysis.ipynb

$(NOTEBOOK_RUN)/summary.json: | $(BIN)/hyperjax
	$(BIN)/hyperjax run $(NOTEBOOK_EXP) --out $(NOTEBOOK_RUN)

# Headless: trains a tiny grid_bias run in a temp dir, executes the notebook on it (nbclient); part of `make test`
notebook-check: install
	$(BIN)/python -m pytest -q tests/test_analysis.py -k notebook

bench: install
	$(BIN)/python benchmarks/bench_train.py
	$(BIN)/python benchmarks/bench_hypernet_apply.py
	$(BIN)/python benchmarks/bench_envs.py --cpu-small

# on a GPU machine: raw env vs our training vs Brax PPO, compile, peak memory (benchmarks/bench_gpu.py);
# on the project's device machine (no package registry) run instead:
#   source benchmarks/device_setup.sh && python3 benchmarks/bench_gpu.py
bench-gpu: install
	$(BIN)/python benchmarks/bench_gpu.py

lint: install
	$(BIN)/ruff check src envs experiments tests benchmarks

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache src/*.egg-info
