# hyperjax: every target sets itself up (creates .venv and installs on first use).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
EXP    ?= grid_rl2
SEEDS  ?= 1
FRAMES ?=
OUT    ?=
SET    ?=

RUN_ARGS := --seeds $(SEEDS) $(if $(FRAMES),--frames $(FRAMES)) $(if $(OUT),--out $(OUT)) $(if $(SET),--set $(SET))

.PHONY: help install run list report test test-fast bench lint clean

help:
	@echo "make run [EXP=name] [SEEDS=n] [FRAMES=n] [OUT=dir] [SET=\"k=v ...\"]  train an experiment"
	@echo "make list | test | test-fast | bench | lint | clean"

$(BIN)/hyperjax: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	@touch $@

install: $(BIN)/hyperjax

run: install
	$(BIN)/hyperjax run $(EXP) $(RUN_ARGS)

list: install
	@$(BIN)/hyperjax list

RUNS ?= runs
REPORT ?= results/report
report: install
	$(BIN)/hyperjax report $(RUNS) --out $(REPORT)

test: install
	$(BIN)/python -m pytest -q

test-fast: install
	$(BIN)/python -m pytest -q -m "not slow"

bench: install
	$(BIN)/python benchmarks/bench_train.py
	$(BIN)/python benchmarks/bench_hypernet_apply.py
	$(BIN)/python benchmarks/bench_envs.py --cpu-small

lint: install
	$(BIN)/ruff check src envs experiments tests benchmarks

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache src/*.egg-info
