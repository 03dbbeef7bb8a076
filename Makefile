# Idempotent set-up and the project's main commands. Everything lives in .venv.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# evaluation targets whose first two the shipped dts_3x3 reaches (in 17-18 s; 8 of the 8 here), so the recordings
# show it working
DEMO_SEED ?= 4

.PHONY: setup demo sim-demo test bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# torch 2.13.0 first: the CPU build lies on this machine's disk; an unpinned torch would pull a CUDA build.
$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# The whole path at a small size: a short dts 3x3 training and its evaluation (it proves the pipeline runs), then
# the shipped SpikingSoft policy on 8 targets (50 s each) with 2 recorded episodes, checked by rerun rrd verify.
demo: setup
	$(BIN)/python train.py ppo=smoke hydra.run.dir=outputs/demo/train
	$(BIN)/python evaluate.py checkpoint=outputs/demo/train episodes=8 batch=8 hydra.run.dir=outputs/demo/eval
	rm -f outputs/demo/pretrained/recording_*.rrd   # an earlier demo's, e.g. of another shipped policy
	$(BIN)/python evaluate.py checkpoint=pretrained/dts_3x3 episodes=8 batch=8 record=2 eval_seed=$(DEMO_SEED) \
		hydra.run.dir=outputs/demo/pretrained
	$(BIN)/rerun rrd verify outputs/demo/pretrained/recording_*.rrd
	@echo "demo artefacts: outputs/demo/train (checkpoint.pt, training_curves.png, logs/), outputs/demo/eval (the smoke run's table.md, metrics.json), outputs/demo/pretrained (the shipped policy's table.md, metrics.json, recording_*.rrd, one per episode: open them with $(BIN)/rerun outputs/demo/pretrained/recording_*.rrd)"

sim-demo: setup
	$(BIN)/python -m spikingsoft.physics.demo

# two workers; a worker that runs out of tests takes some of the other's (a module fixture may be built on both,
# none is costly): on 2 cores 283 s against loadfile's 352 s (2026-12-25, AMD EPYC)
test: setup
	$(BIN)/python -m pytest -q -n 2 --dist worksteal

bench: setup
	$(BIN)/python benchmarks/sim_throughput.py

clean:
	rm -rf $(VENV)
