# The two commands a user needs: `make demo` (the main job) and `make test`.
export MUJOCO_GL ?= egl
PY := .venv/bin/python

.PHONY: setup demo test lint bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@$(PY) -m binpick.tasks.cli demo

test: setup
	@$(PY) -m pytest -q

lint: setup
	@.venv/bin/ruff check .

bench: setup
	@$(PY) -m binpick.tasks.cli bench --out runs/bench.json
	@$(PY) scripts/bench_objects.py
	@$(PY) scripts/bench_sim.py

clean:
	rm -rf .venv .pytest_cache .ruff_cache runs
