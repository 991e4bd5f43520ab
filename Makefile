# The two commands of the README: `make demo` and `make test`. Both set everything up.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup system demo test test-fast lint docs bench fig12 clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev,ray]'
	touch $(STAMP)

setup: $(STAMP) system

system:
	@bash scripts/ensure_llvm.sh
	@bash scripts/ensure_chromium.sh

demo: setup
	$(VENV)/bin/omnistereo design scenes/examples/paper-room.toml --method bisection --out out/demo/rig-bisection.json
	$(VENV)/bin/omnistereo design scenes/examples/paper-room.toml --method analytic --out out/demo/rig-analytic.json
	$(VENV)/bin/omnistereo evaluate scenes/examples/paper-room.toml --out out/demo/evaluate
	$(VENV)/bin/omnistereo design scenes/examples/pillared-corridor.toml --method search --cameras auto --budget-cm 6 --out out/demo/rig-corridor.json
	$(VENV)/bin/omnistereo preview scenes/examples/paper-room.toml --sensor-mm 6.4 --out out/demo/preview
	$(VENV)/bin/omnistereo dataset scenes/examples/dataset-calibration.toml --out out/demo/dataset --limit 4
	$(VENV)/bin/omnistereo dataset verify out/demo/dataset
	$(VENV)/bin/omnistereo tolerance scenes/examples/paper-room.toml --out out/demo/tolerance --trials 20

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# the quick loop while developing: every test not marked slow (make test runs them all)
test-fast: setup lint
	$(PY) -m pytest -q -n 2 --dist worksteal -m "not slow"

test: setup lint
	$(PY) -m pytest -q -n 2 --dist worksteal
	$(VENV)/bin/mkdocs build --strict -q -d out/site

# the reference site (docs/, mkdocs.yml): broken links and anchors fail it; open out/site/index.html
docs: $(STAMP)
	$(VENV)/bin/mkdocs build --strict -d out/site

bench: setup
	$(PY) benchmarks/bench_error_model.py
	$(PY) benchmarks/bench_render.py --scalar
	$(PY) benchmarks/bench_corners.py
	$(PY) benchmarks/bench_vs_povray.py
	$(PY) benchmarks/bench_preview.py
	$(PY) benchmarks/bench_dataset.py
	$(PY) benchmarks/bench_search.py --grid-1cm
	$(PY) benchmarks/bench_calibrate_peer.py --memo
	$(PY) benchmarks/bench_calibrate_real.py
	$(PY) benchmarks/bench_tolerance.py
	$(VENV)/bin/omnistereo simulate --table2 --out out/table2
	$(VENV)/bin/omnistereo simulate --table1 --out out/table1
	$(PY) benchmarks/fig12.py --out out/fig12

fig12: setup
	$(PY) benchmarks/fig12.py --out out/fig12

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
