# rlrn: SUMO ghost-vehicle datasets and the RLRN trainer. `make help` lists the targets.
PYTHON     ?= python3
VENV       ?= .venv
TORCH_SPEC ?= torch==2.13.0
TORCH_INDEX ?=
PRESET     ?= default
OUT        ?= data/$(PRESET)
WORKERS    ?=
MODEL      ?= rlrn-t
DATA       ?= data/default
# `make train PRESET=tiny` names the training preset (tiny | quick | paper); default quick
TRAIN_PRESET := $(if $(filter command line,$(origin PRESET)),$(PRESET),quick)
MODELS     := ego-history baseline rlrn-s rlrn-t cil-net rlrn-wo-c rlrn-wo-r rlrn-f

BIN   := $(VENV)/bin
STAMP := $(VENV)/.install-stamp
WORKERS_ARG := $(if $(WORKERS),--workers $(WORKERS),)

.PHONY: help install test dataset demo bench scenarios train train-all clean-venv

help:
	@echo "make demo                      build, validate and show the default dataset (installs first)"
	@echo "make test                      run the test suite (installs first)"
	@echo "make dataset PRESET=tiny|default|paper OUT=data/NAME [WORKERS=N]"
	@echo "make train MODEL=rlrn-s [DATA=data/default] [PRESET=tiny|quick|paper]   (default preset: quick)"
	@echo "make train-all [DATA=...] [PRESET=...]   the seven models of the paper and its ablations"
	@echo "make bench                     performance figures -> bench/results.json"
	@echo "make scenarios                 regenerate the scenario sources (layout.py) and .net.xml (netconvert)"
	@echo "make install                   create $(VENV): $(TORCH_SPEC) first, then the project [dev]"
	@echo "                               (a GPU build: make install TORCH_SPEC=torch==X TORCH_INDEX=URL)"

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)" $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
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
	$(BIN)/python -m rlrn_model.bench --out bench/results.json

scenarios: $(STAMP)
	$(BIN)/python -m sumo_scenarios.layout
	$(BIN)/python -m sumo_scenarios.build

train: $(STAMP)
	$(BIN)/rlrn-train fit --model $(MODEL) --data $(DATA) --preset $(TRAIN_PRESET)

train-all: $(STAMP)
	@for m in $(MODELS); do $(BIN)/rlrn-train fit --model $$m --data $(DATA) --preset $(TRAIN_PRESET) || exit $$?; done

clean-venv:
	rm -rf $(VENV)
