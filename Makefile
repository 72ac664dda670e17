# The two commands a user needs: `make demo` (the main job) and `make test`; `make docs` builds the site.
export MUJOCO_GL ?= egl
PY := .venv/bin/python

.PHONY: setup demo test docs lint bench clean

setup:
	@bash scripts/setup.sh

demo: setup
	@$(PY) -m binpick.tasks.cli demo

test: setup
	@$(PY) -m pytest -q

docs: setup
	@NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --quiet
	@echo "docs: site/index.html"

lint: setup
	@.venv/bin/ruff check .

bench: setup
	@$(PY) -m binpick.tasks.cli bench --out runs/bench.json
	@$(PY) scripts/bench_objects.py
	@$(PY) scripts/bench_sim.py

clean:
	rm -rf .venv .pytest_cache .ruff_cache runs site
