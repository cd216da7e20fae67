# vgtraj — `make help` lists the targets. Every target creates .venv on first use.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
WORK ?= runs/demo
REAL ?=
CKPT ?=
PRESET ?= demo
DATA ?= $(WORK)/shards

.PHONY: help setup test test-slow test-all lint demo train eval bench-gpu clean

help: ## list the targets
	@grep -hE '^[a-zA-Z_-]+:.*## ' $(MAKEFILE_LIST) | awk 'BEGIN{FS=":.*## "}{printf "  \033[36m%-12s\033[0m %s\n", $$1, $$2}'
	@echo "  variables: TORCH=$(TORCH) (GPU: e.g. TORCH='torch --index-url https://download.pytorch.org/whl/cu124')"
	@echo "             REAL=DIR (ScenarioNet/WOMD scenes for demo)  CKPT=path (eval)  PRESET=$(PRESET) (train)"

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q $(TORCH)
	$(BIN)/pip install -q -c constraints.txt -e '.[dev]'
	@touch $@

setup: $(STAMP) ## create .venv and install vgtraj (TORCH=... overrides the pinned CPU build)

test: $(STAMP) ## the test suite without the slow end-to-end checks (< 10 min on 2 vCPUs)
	$(BIN)/pytest -q -m "not slow"

test-slow: $(STAMP) ## the slow end-to-end checks (the GAN probe, ~5 min); CI runs them after `make test`
	$(BIN)/pytest -q -m slow

test-all: $(STAMP) ## both
	$(BIN)/pytest -q

lint: $(STAMP) ## ruff
	$(BIN)/ruff check vgtraj tests

demo: $(STAMP) ## the whole pipeline on SUMO scenes (or REAL=DIR), ending with a report
	@bash scripts/demo.sh "$(WORK)" "$(REAL)"

train: $(STAMP) ## train PRESET (default demo) on DATA shards
	$(BIN)/vgtraj train --config conf/train/$(PRESET).yaml --data.shards $(DATA)

eval: $(STAMP) ## evaluate CKPT=path against the default data
	@test -n "$(CKPT)" || { echo "usage: make eval CKPT=path/to/last.ckpt [DATA=shards]"; exit 2; }
	$(BIN)/vgtraj eval --real $(DATA) --ckpt $(CKPT) --num 64 --out $(WORK)/eval

clean: ## remove build outputs and runs (keeps .venv)
	rm -rf runs build *.egg-info .pytest_cache .ruff_cache wandb
	find . -name __pycache__ -type d -prune -exec rm -rf {} +

bench-gpu: $(STAMP) ## full-width model on a GPU: generation 15 s / 2 min / 200 s, fp32 + bf16, training throughput
	bash scripts/bench_gpu.sh $(WORK)/bench_gpu
