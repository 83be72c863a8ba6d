# One entry point for every job in the repo. `make help` lists the targets.
# Every target that runs Python depends on the venv stamp, so a fresh clone
# needs nothing but python3, pip, make and g++.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
# Home Assistant, only for its MQTT discovery schema in tests/test_home_assistant.py: a venv
# of its own, since it pins its own aiohttp and ~80 packages (400 MB), not a dev extra.
HA_VENV  := .venv-ha
HA_STAMP := $(HA_VENV)/.installed-stamp
SIL    := firmware/build/sil/rssi_sil

.DEFAULT_GOAL := help
.PHONY: help setup demo test check lint format firmware-test firmware-cross firmware-fuzz sil \
        pytest test-data demo-data model bench bench-infer bench-train bench-sim bench-calibration \
        bench-camera bench-mqtt bench-warmup clean

help: ## list every target with one line each
	@awk 'BEGIN {FS = ":.*## "} /^[a-zA-Z_-]+:.*## / {printf "  %-16s %s\n", $$1, $$2}' $(MAKEFILE_LIST)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	@touch $@

$(HA_STAMP):
	@test -x $(HA_VENV)/bin/python || $(PYTHON) -m venv $(HA_VENV)
	$(HA_VENV)/bin/pip install -q 'homeassistant==2024.3.3'
	@touch $@

setup: $(STAMP) ## create .venv and install the host package with its dev tools

demo: $(STAMP) ## live inference with the shipped model on the bundled demo recording (ARGS='...': more host.infer flags)
	$(PY) -m host.infer --onnx models/lstm.onnx $(ARGS)

test: $(STAMP) firmware-test firmware-cross sil lint pytest ## every test: firmware unit tests, cross-compile, lint, pytest

firmware-test: ## build and run the firmware's native unit tests with the host g++
	$(MAKE) -C firmware test

firmware-cross: ## compile the firmware's portable library for the ESP8266 (xtensa-lx106), print its size
	$(MAKE) -C firmware cross

firmware-fuzz: ## 10^6 mutated frames per link through the C++ decoders (ASan+UBSan), undetected corruption per mutation kind
	$(MAKE) -C firmware fuzz

sil: ## build the software-in-the-loop binary (the node and coordinator sources on a host HAL)
	$(MAKE) -C firmware sil

lint: $(STAMP) ## ruff, the layer contract (import-linter) and mypy over the Python sources (must be clean)
	$(PY) -m ruff check host export tests
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy

check: $(STAMP) lint ## lint plus the fast tests (those not marked slow): under 90 s on the 2-core CCU
	$(PY) -m pytest -m "not slow"

format: $(STAMP) ## ruff's import sorting and autofixes
	$(PY) -m ruff check --fix host export tests

# pytest-xdist: one worker per CPU (WORKERS=0: all in one process); --dist loadscope: a
# module on one worker, the tests that depend on wall-clock pacing (tests/support/tiers.py
# REALTIME) all on one (tests/conftest.py).
WORKERS ?= logical
pytest: $(STAMP) $(HA_STAMP) sil ## the Python test suite on every CPU (pytest-xdist; ends with pytest's summary line)
	$(PY) -m pytest -n $(WORKERS) --dist loadscope

test-data: $(STAMP) sil ## regenerate tests/data and tests/vectors byte for byte from the SIL build
	$(MAKE) -C firmware test-data PY=$(abspath $(PY))

model: $(STAMP) sil ## retrain the shipped LSTM from models/recipes/shipped.json, export + verify models/lstm.onnx, score unseen layouts
	$(PY) -m host.release --recipe models/recipes/shipped.json --out models/lstm.onnx --work build/model --force

demo-data: $(STAMP) sil ## regenerate the bundled demo recording (a new session, seed 11, in trained layout day 0, through the SIL)
	$(PY) -m host.sim.sil_recording --out host/data/demo --day 0 --minutes 1.5 --seed 11

bench: $(STAMP) sil ## run every benchmark (python -m host.bench NAME), each printing its table
	@for name in $$($(PY) -c "from host.bench.__main__ import available; print(*available())"); do \
		echo "== python -m host.bench $$name"; $(PY) -m host.bench $$name || exit 1; done

bench-sim: $(STAMP) ## simulator speed: a 60-minute session at 20 Hz on one core
	$(PY) -m host.bench sim

bench-calibration: $(STAMP) ## the tracked calibration: filter and NLL per window, the whole choice per motion prior
	$(PY) -m host.bench calibration

bench-camera: $(STAMP) ## camera tracker: frames/s at 1280x720 on one core, RMS error, distractors
	$(PY) -m host.bench camera

bench-train: $(STAMP) ## the paper's full LSTM configuration (3000 x 1024) on this machine
	$(PY) -m host.bench train

bench-mqtt: $(STAMP) ## host.infer --mqtt on the demo with the broker stopped 10 s mid-run: tick p50/p99, late ticks, resume
	$(PY) -m host.bench mqtt

bench-infer: $(STAMP) ## onnxruntime vs PyTorch latency, end-to-end latency, capacity in targets
	$(PY) -m host.bench infer

bench-warmup: $(STAMP) sil ## the stated interval's coverage while the window warms up and after (MODEL=F)
	$(PY) -m host.bench warmup $(if $(MODEL),--onnx $(MODEL))

bench-rawlog: $(STAMP) ## raw.bin reader on mutated files: records recovered, skips, undetected corruptions
	$(PY) -m host.bench rawlog

clean: ## remove build outputs (keeps .venv)
	$(MAKE) -C firmware clean
	rm -rf build .pytest_cache .ruff_cache
