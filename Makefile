# Pipeline entry points. `make setup` is idempotent; every other target depends on it.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
YADE  := $(PY) /usr/bin/yade -n -j1 -x
STAMP := $(VENV)/.setup-done
APT_PACKAGES := yade python3-venv python3-numba python3-numpy python3-scipy python3-matplotlib python3-h5py \
	python3-sklearn python3-pandas python3-networkx python3-dask python3-distributed \
	python3-rasterio python3-tqdm python3-pytest python3-optuna

.PHONY: setup test demo rockfall-demo impact-demo db-reduced db-offgrid fragmentation-models validation \
	calibrate-granite clean-cache

setup: $(STAMP)

$(STAMP): requirements.txt constraints.txt
	@if ! dpkg -s $(APT_PACKAGES) >/dev/null 2>&1; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PACKAGES); fi
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q -r requirements.txt -c constraints.txt
	@touch $(STAMP)

test: setup
	$(PY) -m pytest -q tests

# The main job on the bundled default scene: the quarry slope with and without fragmentation, one DEM impact.
demo: setup rockfall-demo impact-demo

MODEL := fragmentation/models/nn.joblib
rockfall-demo: setup
	$(PY) -m rockfall demo out/rockfall_demo $(if $(wildcard $(MODEL)),--model $(MODEL),)

# One impact of the bundled default block, with its plots (out/impact_demo/).
impact-demo: setup
	mkdir -p out/impact_demo
	$(YADE) yade_scripts/impact.py --velocity 60 --incidence 90 --ground-young 20e9 \
		--particles 600 --out out/impact_demo/impact.json --plots out/impact_demo

# The pipeline behind the bundled data: impact database (committed in database/data/), fragmentation models
# (committed in fragmentation/models/). Each step resumes where it stopped.
db-reduced: setup
	$(PY) -m database run database/specs/reduced_grid_250.toml --out database/data/reduced_grid_250.h5 -j 2

db-offgrid: setup
	$(PY) -m database run database/specs/offgrid_lhs40_250.toml --out database/data/offgrid_lhs40_250.h5 -j 2

fragmentation-models: setup
	$(PY) -m fragmentation train --database database/data/reduced_grid_250.h5 \
		--test-database database/data/offgrid_lhs40_250.h5 --out fragmentation/models

# Granite of Table 3-2 end to end (resumable; results in calibration/results/ were made this way).
calibrate-granite: setup
	$(PY) -m calibration run calibration/materials/granite.toml --out out/calibration/granite --workers 1 \
		--optimiser optuna-tpe --max-evaluations 26 --local-evaluations 10

# Impact runs beside the reference's Tables 4-1...4-3 (VALIDATION.md).
validation: setup
	$(PY) benchmarks/validate_impacts.py --out out/validation

clean-cache:
	rm -rf .cache
