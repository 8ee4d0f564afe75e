# One command each: `make demo` (the main job), `make test` (what CI runs), `make bench`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= runs/demo
WORKERS ?= 2
SEEDS ?= 5

.PHONY: demo test bench reproduce reproduce-alert sanity d3rlpy lint clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# torch is installed first and pinned: on this machine 2.13.0 is the local CPU build.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet "torch==2.13.0" || $(BIN)/pip install --quiet "torch>=2.4,<2.14"
	$(BIN)/pip install --quiet -e ".[dev]"
	touch $(STAMP)

# The demo reproduction: dataset, every learner, evaluation, figures and table in about five minutes.
demo: $(STAMP)
	$(BIN)/covert-hunt reproduce --preset demo --seeds 1 --workers $(WORKERS) --out $(OUT)

# The paper preset (Table I), 5 seeds x 200 test episodes, on a local Ray with WORKERS workers; rerun to resume.
# CONTINUE=docs takes the stages the published ledger holds (docs/ledger/) and runs only the rest.
CONTINUE ?=
FROM := $(if $(CONTINUE),--continue-from $(CONTINUE))
reproduce: $(STAMP)
	$(BIN)/covert-hunt reproduce --preset paper --seeds $(SEEDS) --workers $(WORKERS) --out runs/paper --publish docs $(FROM)

# Where being heard costs the hunt: every learner retrained on the alert-gated scenario's own dataset,
# 3 seeds x 200 test episodes, published to docs/alert-gated/ (its own results page).
reproduce-alert: $(STAMP)
	$(BIN)/covert-hunt reproduce --preset alert-gated --workers $(WORKERS) --out runs/alert-gated --publish docs/alert-gated $(FROM)

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks studies
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_data.py
	$(BIN)/python benchmarks/bench_amadp.py
	$(BIN)/python benchmarks/bench_learners.py

# Offline-RL learners on Gymnasium Pendulum-v1 (independent of the hunt), ~6 min.
sanity: $(STAMP)
	$(BIN)/python studies/sanity_offline_rl.py

# The package's offline-RL learners against d3rlpy's on the same transitions and episodes (benchmark-only
# extra; d3rlpy pins gymnasium 1.0.0, so it is installed without its pins beside its other requirements).
D3RLPY_DATA ?= runs/paper
d3rlpy: $(STAMP)
	$(BIN)/pip install --quiet -e ".[dev,d3rlpy]" && $(BIN)/pip install --quiet --no-deps "d3rlpy==2.8.1"
	$(BIN)/python benchmarks/d3rlpy_check.py --dataset $(D3RLPY_DATA) --out runs/d3rlpy-heading
	$(BIN)/python benchmarks/d3rlpy_check.py --dataset $(D3RLPY_DATA) --out runs/d3rlpy-heading-per-hunter --algos iql --batch-per-hunter

lint: $(STAMP)
	$(BIN)/ruff check --fix src tests benchmarks studies

clean:
	rm -rf $(VENV) runs .pytest_cache
