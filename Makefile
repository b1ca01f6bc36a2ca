# Two entry points for a fresh machine (see README "Quick start"):
#   make run    set up, then run the main job
#   make test   set up, then run the whole test suite (what CI runs)
VENV := .venv
PY   := $(VENV)/bin/python

.PHONY: setup run test bench
setup: $(VENV)/.installed node_modules/.installed

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet -e '.[test]'
	$(PY) -m rigloop.downhole.marg_c          # the C build of the MARG filter (rigloop orient)
	touch $@

# the MicroPython WebAssembly interpreter, pinned in package.json / package-lock.json
node_modules/.installed: package.json package-lock.json
	npm ci --no-audit --no-fund
	touch $@

run: setup
	$(VENV)/bin/rigloop fw check
	$(VENV)/bin/rigloop hil run

test: setup
	$(PY) -m pytest tests

bench: setup
	$(PY) tests/benchmarks/bench_rig_controller.py
	$(PY) tests/benchmarks/bench_hil.py
	$(PY) tests/benchmarks/bench_tx_dsp.py
	$(PY) tests/benchmarks/bench_link.py
	$(PY) tests/benchmarks/bench_decode.py
	$(PY) tests/benchmarks/bench_orient.py
	$(PY) tests/benchmarks/bench_model.py
	$(PY) tests/benchmarks/bench_dataset.py
	$(PY) tests/benchmarks/bench_analyze.py
	$(PY) tests/benchmarks/bench_autodrill.py
