# iakt — make targets. `make demo` runs the main job, `make test` the tests; both install first.
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test lint bench demo clean

install: $(STAMP)

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e '.[dev]'
	touch $(STAMP)

test: install
	$(PY) -m pytest

lint: install
	$(VENV)/bin/ruff check iakt_cli tests benchmarks
	$(VENV)/bin/mypy iakt_cli

bench: install
	$(VENV)/bin/pip install -q -e '.[bench]'
	$(PY) benchmarks/run_all.py

demo: install
	$(VENV)/bin/iakt teach --mode vtd --demos 3 --demonstrator expert --seed 1 --out runs/demo
	$(VENV)/bin/iakt align runs/demo/demo_01.mcap runs/demo/demo_02.mcap runs/demo/demo_03.mcap --out runs/demo/aligned
	$(VENV)/bin/iakt learn runs/demo/demo_01.mcap runs/demo/demo_02.mcap runs/demo/demo_03.mcap --out runs/demo/model.json
	$(VENV)/bin/iakt replay runs/demo/model.json --stiffness 4000 --out runs/demo/replay.mcap

clean:
	rm -rf $(VENV) runs .pytest_cache
