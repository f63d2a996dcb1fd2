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
RUNS       ?= runs
SEEDS      ?= 1
DISTANCES  ?=
REPORT_MODELS ?= ego-history baseline cil-net rlrn-s rlrn-t
EPISODES   ?= 3
EGOS       ?= 1
ROUNDS     ?= 3
ROLLOUT_GHOSTS ?= none
ROW_WEIGHT ?=
# `make train PRESET=tiny` names the training preset (tiny | quick | paper); default quick
TRAIN_PRESET := $(if $(filter command line,$(origin PRESET)),$(PRESET),quick)
MODELS     := ego-history baseline rlrn-s rlrn-t cil-net rlrn-wo-c rlrn-wo-r rlrn-f

BIN   := $(VENV)/bin
STAMP := $(VENV)/.install-stamp
WORKERS_ARG := $(if $(WORKERS),--workers $(WORKERS),)

.PHONY: help install test dataset demo reproduce report bench scenarios train train-all drive dagger clean-venv

help:
	@echo "make demo                      default dataset, 5 models (quick) + rlrn-t at D = 10 m, the report (installs first; ~32 min)"
	@echo "make report [DATA=...] [RUNS=runs] [SEEDS=3] [DISTANCES=\"30 50\"]   tables, claims, ghost diagnostics"
	@echo "                               -> reports/<data>/ (SEEDS, DISTANCES: train the missing runs first)"
	@echo "make reproduce                 the paper presets: all models, 3 seeds, the report (hours on a CPU)"
	@echo "make test                      run the test suite (installs first)"
	@echo "make dataset PRESET=tiny|default|paper OUT=data/NAME [WORKERS=N]"
	@echo "make train MODEL=rlrn-s [DATA=data/default] [PRESET=tiny|quick|paper]   (default preset: quick)"
	@echo "make train-all [DATA=...] [PRESET=...]   the paper's seven models and the ego-history null model"
	@echo "make drive MODEL=rlrn-t [DATA=data/default] [EPISODES=3] [EGOS=1]   closed loop in SUMO: the model, the"
	@echo "                               expert and the fooled expert, with and without ghosts -> reports/<data>/"
	@echo "make dagger MODEL=rlrn-t [DATA=data/default] [ROUNDS=3] [ROLLOUT_GHOSTS=none|tracks] [ROW_WEIGHT=equal|time]"
	@echo "                               DAgger: drive the latest run mixed with the expert (tracks: with the"
	@echo "                               loop's ghost tracks), record, aggregate, retrain (time: rows weighed by"
	@echo "                               the driving they stand for) -> dagger/<model>-<run>/ (resumes)"
	@echo "make bench                     performance figures -> bench/results.json"
	@echo "make scenarios                 regenerate the scenario sources (layout.py) and .net.xml (netconvert)"
	@echo "make install                   create $(VENV): $(TORCH_SPEC) first, then the project [dev,train,ray]"
	@echo "                               (a GPU build: make install TORCH_SPEC=torch==X TORCH_INDEX=URL)"

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "$(TORCH_SPEC)" $(if $(TORCH_INDEX),--index-url $(TORCH_INDEX))
	$(BIN)/python -m pip install --quiet -e ".[dev,train,ray]"
	@touch $@

test: $(STAMP)
	$(BIN)/python -m pytest -q

dataset: $(STAMP)
	$(BIN)/rlrn-data build --preset $(PRESET) --out '$(OUT)' $(WORKERS_ARG)

demo: $(STAMP)
	$(BIN)/python -m rlrn_model.demo

reproduce: $(STAMP)
	$(BIN)/python -m rlrn_model.demo --data-preset paper --train-preset paper --models all --seeds 3

report: $(STAMP)
	@if [ "$(SEEDS)" -gt 1 ]; then for s in $$(seq 0 $$(($(SEEDS) - 1))); do for m in $(REPORT_MODELS); do \
	  $(BIN)/rlrn-train fit --model $$m --data '$(DATA)' --preset $(TRAIN_PRESET) --seed $$s --resume --out $(RUNS) \
	  || exit $$?; done; done; fi
	@for d in $(DISTANCES); do $(BIN)/rlrn-train fit --model rlrn-t --data '$(DATA)' --preset $(TRAIN_PRESET) --resume \
	  --out $(RUNS) --run-id $(TRAIN_PRESET)-D$$d --set model.confidence_range=$$d --set model.relation_range=$$d \
	  || exit $$?; done
	$(BIN)/rlrn-train report --data '$(DATA)' --runs $(RUNS)

bench: $(STAMP)
	$(BIN)/python -m rlrn_data.bench --out bench/results.json
	$(BIN)/python -m rlrn_model.bench --out bench/results.json

scenarios: $(STAMP)
	$(BIN)/python -m sumo_scenarios.layout
	$(BIN)/python -m sumo_scenarios.build

train: $(STAMP)
	$(BIN)/rlrn-train fit --model $(MODEL) --data '$(DATA)' --preset $(TRAIN_PRESET)

train-all: $(STAMP)
	@for m in $(MODELS); do $(BIN)/rlrn-train fit --model $$m --data '$(DATA)' --preset $(TRAIN_PRESET) || exit $$?; done

drive: $(STAMP)
	$(BIN)/rlrn-train drive --model $(MODEL) --data '$(DATA)' --runs $(RUNS) --episodes $(EPISODES) --egos $(EGOS)

dagger: $(STAMP)
	$(BIN)/rlrn-train dagger --model $(MODEL) --data '$(DATA)' --runs $(RUNS) --rounds $(ROUNDS) \
		--rollout-ghosts $(ROLLOUT_GHOSTS) $(if $(ROW_WEIGHT),--row-weight $(ROW_WEIGHT)) $(WORKERS_ARG)

clean-venv:
	rm -rf $(VENV)
