# The two commands a newcomer needs: `make run` (the main job) and `make test`.
PY := .venv/bin/python
PIP := .venv/bin/pip

.PHONY: setup run test lint format bench clean

.venv/.installed: pyproject.toml
	python3 -m venv .venv
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e ".[dev]"
	touch .venv/.installed

setup: .venv/.installed

run: setup
	.venv/bin/drivelab run

test: setup
	.venv/bin/ruff check .
	.venv/bin/ruff format --check .
	$(PY) -m pytest

lint: setup
	.venv/bin/ruff check --fix .
	.venv/bin/ruff format .

bench: setup
	$(PY) -m workers.sim.bench

clean:
	rm -rf .venv build *.egg-info
