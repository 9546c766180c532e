# The two commands a newcomer needs: `make run` (the main job) and `make test`.
PY := .venv/bin/python
PIP := .venv/bin/pip

.PHONY: setup system run test lint format bench clean

.venv/.installed: pyproject.toml
	python3 -m venv .venv
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -e ".[dev]"
	touch .venv/.installed

# The pages' libraries (uPlot, three.js), pinned by the lock file and served by the API.
web/node_modules/.installed: web/package.json web/package-lock.json
	cd web && npm ci --no-audit --no-fund --loglevel=error
	# three.js's examples (loaders, exporters, webxr, physics, ...) fetch code from CDNs; no
	# page uses them (the API serves only three/build), so only controls/ is kept (the static
	# test proves that the API does not serve it).
	find web/node_modules/three/examples/jsm -mindepth 1 -maxdepth 1 ! -name controls -exec rm -rf {} +
	touch web/node_modules/.installed

system:
	bash .ci/install-system-packages

setup: .venv/.installed web/node_modules/.installed system

run: .venv/.installed web/node_modules/.installed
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
	rm -rf .venv build *.egg-info web/node_modules
