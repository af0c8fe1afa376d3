# Fresh machine: `make demo` sets everything up and runs the main job; `make test` runs the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
SCENARIO ?= scenes/default.yaml
OUT ?= out/default
export MUJOCO_GL ?= egl

.PHONY: setup demo scan test lint format models bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml scripts/setup/install_system_deps.sh
	bash scripts/setup/install_system_deps.sh
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	# scanbot's bytecode, for environments that set PYTHONDONTWRITEBYTECODE (Docker's Python
	# images, the machine the README's figures come from): else every process compiles it again
	$(PY) -m compileall -q scanbot
	touch $@

demo: setup
	$(VENV)/bin/scanbot run $(SCENARIO) --out $(OUT) --rerun $(OUT).rrd

# both cores: a test file per worker, so its module fixtures are built once
test: setup
	CI=1 $(PY) -m pytest -q -n 2 --dist loadfile

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) scripts/check/check_layout.py

format: setup
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

models: setup
	$(PY) scripts/setup/build_models.py

bench: setup
	$(PY) scripts/bench/bench_scan.py

clean:
	rm -rf out .pytest_cache
