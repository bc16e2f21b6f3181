# Unknown-mass quadrotor flight control on ROS 2 Jazzy (PyPI wheels).
#   make run    set up if needed, fly `airdrop` with fo_ib and pid under ideal, then
#               under realistic conditions; print the comparison of each
#   make test   set up if needed, colcon build + colcon test + system tests
#   make bench  every benchmark -> docs/benchmarks.md;  make soak  the 20 min soak run
#   make fuzz   hostile input on every input topic, 150 s simulated (test/test_fuzz.py)
#   make paper  every scenario of the paper under ideal and realistic conditions ->
#               runs/paper/ (its ten figures and paper.md; docs/paper/ is a copy)
SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-$(shell sha1sum requirements.lock | cut -c1-12)
ENV := . scripts/env.sh &&
PACKAGES := $(wildcard src/*/package.xml)
SOURCES := $(shell find src config -type f \( -name '*.py' -o -name '*.xml' -o -name '*.cfg' -o -name '*.yaml' \) -not -path '*/__pycache__/*')
BUILD_STAMP := install/.built

.PHONY: setup build test unit-test system-test run paper bench bench-deps bench-tuning soak fuzz clean

setup: $(BUILD_STAMP)

# Virtual environment with the pinned wheel set; redone when the lock changes.
$(STAMP): requirements.lock
	@echo "== setting up $(VENV) (pinned versions from requirements.lock)"
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-input --no-deps -r requirements.lock
	touch $@

# colcon build; skipped when no source, config or lock changed since the last one.
$(BUILD_STAMP): $(STAMP) $(SOURCES) $(PACKAGES)
	@echo "== colcon build"
	$(ENV) colcon --log-base log build --base-paths src --build-base build --install-base install \
	  --event-handlers console_cohesion- console_stderr- summary+ status- \
	  || { echo "colcon build failed: see log/latest_build/"; exit 1; }
	@echo "== compiling the numba kernels into their cache (python -m quad_sim.warm)"
	$(ENV) python -m quad_sim.warm
	touch $@

build: $(BUILD_STAMP)

# Sequential: the node tests include realtime ones (500 Hz and 100 Hz periods
# measured), which miss their periods when two packages' tests share 2 cores.
unit-test: $(BUILD_STAMP)
	@echo "== colcon test (package unit and node tests)"
	$(ENV) colcon --log-base log test --executor sequential --base-paths src --build-base build --install-base install \
	  --event-handlers console_direct- summary+ status- --return-code-on-test-failure \
	  --pytest-args -q -p no:cacheprovider
	$(ENV) colcon test-result --test-result-base build --verbose

system-test: $(BUILD_STAMP)
	@echo "== system tests (test/)"
	$(ENV) python -m pytest -q -p no:cacheprovider test

test: unit-test system-test

# The pid baseline is expected to fail airdrop's criteria: shown, not a failure of `make run`.
# Ideal first (the paper's assumptions, runs/airdrop as ever), then the same
# comparison with a real state estimate and vehicle (config/conditions/realistic.yaml).
run: $(BUILD_STAMP)
	scripts/ros2run quad_sim run_scenario airdrop --compare --no-fail-on-criteria --out runs/airdrop
	scripts/ros2run quad_sim run_scenario airdrop --compare --no-fail-on-criteria \
	  --conditions realistic --out runs/airdrop-realistic

# The paper reproduced: 7 scenarios x {ideal, realistic} x {fo_ib, pid}, 28 lockstep
# flights (about 25 min here), then the figures and claims from the bags.
# QUAD_PAPER_ARGS=--reuse flies only the runs not yet in runs/paper/.
paper: $(BUILD_STAMP)
	scripts/ros2run quad_sim make_paper --out runs/paper $${QUAD_PAPER_ARGS:-}

# Benchmark-only dependencies (rotorpy, pinned with its hash) go to .bench-site/,
# on the path of the benchmarks only: never into the runtime venv or its lock.
BENCH_SITE := .bench-site
BENCH_STAMP := $(BENCH_SITE)/.installed-$(shell sha1sum bench/requirements-bench.lock | cut -c1-12)

$(BENCH_STAMP): bench/requirements-bench.lock $(STAMP)
	@echo "== installing benchmark-only dependencies into $(BENCH_SITE)/"
	rm -rf $(BENCH_SITE)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-input --no-deps \
	  --require-hashes --target $(BENCH_SITE) -r bench/requirements-bench.lock
	touch $@

bench-deps: $(BENCH_STAMP)

# Every benchmark, figures as ratios against a baseline run in the same
# invocation; writes docs/benchmarks.md (about 15 min). Not part of `make test`.
bench: $(BUILD_STAMP) $(BENCH_STAMP)
	$(ENV) python bench/make_bench.py

# The soak run: 10 min simulated of spraying and spiral in lockstep (about
# 20 min); the next `make bench` puts bench/results/soak.json into docs/benchmarks.md.
soak: $(BUILD_STAMP)
	@mkdir -p bench/results
	$(ENV) python bench/bench_soak.py --duration 600 --json bench/results/soak.json

# Issue #8 item 5: the wall time of the full `tune_gains --algorithm all` (default
# budget; about 10-20 min); the next `make bench` quotes bench/results/tuning_full.json.
bench-tuning: $(BUILD_STAMP)
	@mkdir -p bench/results
	$(ENV) python bench/bench_tuning.py --full-only --json bench/results/tuning_full.json

# Hostile input on every input topic for QUAD_FUZZ_DURATION_S of simulated flight
# (default 150 s: about 10 min here, over 100,000 messages): test/test_fuzz.py's oracle, a
# fuzzed lockstep run's odometry equal to a clean one's. QUAD_FUZZ_SEED picks the seed.
fuzz: $(BUILD_STAMP)
	$(ENV) QUAD_FUZZ_DURATION_S=$${QUAD_FUZZ_DURATION_S:-150} python -m pytest -q -s -p no:cacheprovider test/test_fuzz.py

clean:
	rm -rf build install log $(BENCH_SITE)
