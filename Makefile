# rlrn: SUMO ghost-vehicle datasets and the RLRN trainer. `make help` lists the targets.
PYTHON     ?= python3
VENV       ?= .venv
TORCH_SPEC ?= torch==2.13.0
PRESET     ?= default
OUT        ?= data/$(PRESET)
WORKERS    ?=
MODEL      ?= rlrn-t
DATA       ?= data/default
TRAIN_PRESET ?= quick

BIN   := $(VENV)/bin
STAMP := $(VENV)/.install-stamp
WORKERS_ARG := $(if $(WORKERS),--workers $(WORKERS),)

.PHONY: help install test dataset demo bench scenarios train train-all report clean-venv

help:
	@echo "make demo                      build, validate and show the default dataset (installs first)"
	@echo "make test                      run the test suite (installs first)"
	@echo "make dataset PRESET=tiny|default|paper OUT=data/NAME [WORKERS=N]"
	@echo "make train MODEL=rlrn-s [DATA=data/default] [TRAIN_PRESET=quick]"
	@echo "make bench                     performance figures -> bench/results.json"
	@echo "make scenarios                 regenerate the committed .net.xml files with netconvert"
	@echo "make install                   create $(VENV): $(TORCH_SPEC) first, then the project [dev]"

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)"
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@touch $@

test: $(STAMP)
	$(BIN)/python -m pytest -q

dataset: $(STAMP)
	$(BIN)/rlrn-data build --preset $(PRESET) --out $(OUT) $(WORKERS_ARG)

demo: $(STAMP)
	$(BIN)/rlrn-data build --preset default --out data/default $(WORKERS_ARG)
	$(BIN)/rlrn-data validate data/default
	$(BIN)/rlrn-data info data/default
	$(BIN)/rlrn-data show data/default --out data/default-sample.png

bench: $(STAMP)
	$(BIN)/python -m rlrn_data.bench --out bench/results.json

scenarios: $(STAMP)
	$(BIN)/python -m sumo_scenarios.build

train: $(STAMP)
	$(BIN)/rlrn-train fit --model $(MODEL) --data $(DATA) --preset $(TRAIN_PRESET)

clean-venv:
	rm -rf $(VENV)
