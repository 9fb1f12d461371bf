# Pipeline entry points. `make setup` is idempotent; every other target depends on it.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
DEM_SCENE := $(PY) -m rockfrag.yade
STAMP := $(VENV)/.setup-done
APT_PACKAGES := yade util-linux python3-venv python3-numba python3-numpy python3-scipy python3-matplotlib python3-h5py \
	python3-sklearn python3-pandas python3-networkx python3-dask python3-distributed \
	python3-rasterio python3-tqdm python3-pytest python3-optuna \
	python3-nbclient python3-nbformat python3-ipykernel

.PHONY: setup test demo rockfall-demo impact-demo fragmentation-models validation \
	calibrate-granite clean-cache materials calibrations database adaptive models learning-curve maps \
	pipeline-status readme-figures db-snapshot demo-model \
	case-california case-rossing case-argyle cases

setup: $(STAMP)

# The packages are installed editable (pyproject.toml) without dependencies and without build isolation:
# Debian's setuptools builds it offline and pip never touches Debian's scientific stack.
$(STAMP): requirements.txt constraints.txt pyproject.toml
	@if ! dpkg -s $(APT_PACKAGES) python3-setuptools python3-wheel >/dev/null 2>&1; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(APT_PACKAGES) \
		python3-setuptools python3-wheel; fi
	@test -x $(PY) || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q -r requirements.txt -c constraints.txt
	$(PY) -m pip install -q --no-deps --no-build-isolation -c constraints.txt -e .
	@touch $(STAMP)

test: setup
	$(PY) -m pytest -q tests

# The main job on the bundled default scene: the quarry slope with and without fragmentation, one DEM impact.
demo: setup rockfall-demo impact-demo

# the demo's fragmentation model: the distributional model of database v2 (fragmentation/models/v2/README.md,
# refreshed from the pipeline by `make demo-model`), asked about the sandstone this package calibrated under
# the same model version (dem-2; calibration/results/dem-2/README.md)
MODEL         := fragmentation/models/v2/resample.joblib
DEMO_MATERIAL := calibration/results/dem-2/sandstone/result.json
rockfall-demo: setup
	$(PY) -m rockfall demo out/rockfall_demo $(if $(wildcard $(MODEL)),--model $(MODEL),) \
		$(if $(wildcard $(DEMO_MATERIAL)),--material $(DEMO_MATERIAL),)

# The README's figures (docs/images/) from the demo's outputs: run after the demo's model or scene changes.
README_FIGURES := rockfall_comparison:rockfall_demo/comparison/comparison \
	rockfall_map_fragmentation:rockfall_demo/with_fragmentation/map rockfall_hazard:rockfall_demo/with_fragmentation/hazard \
	rockfall_barrier_design:rockfall_demo/comparison/barrier_design_comparison \
	rockfall_barrier_hist:rockfall_demo/with_fragmentation/barrier_hist \
	rockfall_flyrock:rockfall_demo/with_fragmentation/flyrock \
	rockfall_size_exponent:rockfall_demo/with_fragmentation/size_exponent impact_energy:impact_demo/energy \
	impact_fragments:impact_demo/fragments
readme-figures: demo
	$(foreach f,$(README_FIGURES),cp out/$(word 2,$(subst :, ,$(f))).png docs/images/$(word 1,$(subst :, ,$(f))).png;)

# One impact of the bundled default block, with its plots (out/impact_demo/).
impact-demo: setup
	mkdir -p out/impact_demo
	$(DEM_SCENE) impact --velocity 60 --incidence-deg 90 --ground-young 20e9 --n-particles 600 --out out/impact_demo/impact.json --plots out/impact_demo

# The pipeline behind the bundled data: impact database (committed in database/data/), fragmentation models
# (committed in fragmentation/models/v1/: the first round's stand-in; database v2 is the pipeline below). Each step
# resumes where it stopped.
fragmentation-models: setup
	$(PY) -m fragmentation train --database database/data/reduced_grid_250.h5 \
		--test-database database/data/offgrid_lhs40_250.h5 --out fragmentation/models/v1

# Impact runs beside the reference's Tables 4-1...4-3 (VALIDATION.md).
validation: setup
	$(PY) -m benchmarks validate_impacts --out out/validation

clean-cache:
	rm -rf .cache

# ---------------------------------------------------------------------------------------------------------
# Pipeline with file targets (README "Pipeline"): lab data -> calibration at the database's block resolution
# -> impact database -> fragmentation models -> rockfall rasters and maps. make rebuilds only what is stale;
# every result has a <target>.provenance.json (input sha256, code and model versions, command). Data
# dependencies only: a code change re-runs nothing by itself (the recorded versions tell what made what). Each
# rule is one step; what a step decides (resume, reuse, retrain) is in pipeline/steps.py.
PIPE         := out/pipeline
DB           := v2
DB_SPEC      := database/specs/$(DB)_train.toml
STORE        := $(PIPE)/db/$(DB)_train.h5
# the held-out sets the models are judged on; no design step reads them
TEST_STORES  := $(PIPE)/db/$(DB)_test.h5 $(PIPE)/db/$(DB)_test_b.h5
DB_COMMITTED := database/data/$(DB)
DB_JOBS      := 2
MODELS       := $(PIPE)/models
CAL_RESULTS  := calibration/results
CAL_RUNS     := out/calibration
# the model structure's committed design (D-083; made by `python -m calibration design --porosity 0.3`): the
# calibration fits its surrogate and verifies at most three proposals by simulation
CAL_DESIGN   := calibration/designs/d12/design.json
CAL_OPTS     :=              # further options of `python -m calibration run`
# the database's materials (lac_du_bonnet: the reference's Table 3-5 check of a structure, at its own specimen)
MATERIALS    := $(filter-out lac_du_bonnet,$(basename $(notdir $(wildcard calibration/materials/*.toml))))
MAP_MATERIAL := sandstone
SCENE        := $(PIPE)/scene/quarry
MAPS         := $(PIPE)/maps
PIPELINE     := $(PY) -m pipeline

# 1. the lab-data input at the database's resolution (spheres per block, [fixed] n_particles of the training
# spec, in the path: a spec edit that keeps it re-runs no calibration, a new one re-runs all)
DB_PARTICLES := $(or $(shell python3 -c 'import sys, tomllib; print(tomllib.load(open(sys.argv[1], "rb"))["fixed"]["n_particles"])' $(DB_SPEC) 2>/dev/null),unknown)
MATERIAL_AT  := $(PIPE)/materials/$(DB_PARTICLES)
$(MATERIAL_AT)/%.toml: calibration/materials/%.toml | $(STAMP) $(DB_SPEC)
	$(PIPELINE) material $< --spec $(DB_SPEC) --out $@

# 2. calibration on the design, resumable (its runs cached beside the design); result.json is committed and kept
# while its recorded input hashes are the present ones
$(CAL_RESULTS)/%/result.json: $(MATERIAL_AT)/%.toml $(CAL_DESIGN) | $(STAMP)
	$(PIPELINE) calibrate $< --source calibration/materials/$*.toml --runs $(CAL_RUNS)/$(DB_PARTICLES)/$* --design $(CAL_DESIGN) --out $@ -- $(CAL_OPTS)

# 3. impact stores: a sweep resumes (from the committed partial store when there is none here yet); its
# provenance is written once it is complete
$(PIPE)/db/%.h5.provenance.json: database/specs/%.toml | $(STAMP)
	$(PIPELINE) store $< --out $(PIPE)/db/$*.h5 --resume-from $(DB_COMMITTED) -j $(DB_JOBS)

# While a long sweep runs: the partial stores and the adaptive batches designed so far copied into DB_SNAPSHOT_TO
# (default $(DB_COMMITTED), to be committed) and verified there
DB_SNAPSHOT_TO := $(DB_COMMITTED)
db-snapshot: | $(STAMP)
	$(PIPELINE) snapshot --to $(DB_SNAPSHOT_TO) --stores $(STORE) $(TEST_STORES) $(ADAPT_STORES) --batches $(ADAPT_SPECS:%/spec.toml=%)

# 3b. adaptive stage: batch k of N_ADAPT impacts goes where a resample model of $(STORE) and the batches before
# k is most uncertain (packing seeds 200000 + 10000 k + i), designed once and committed (db-snapshot)
N_ADAPT       := 512
ADAPT_BATCHES := 1 2 3 4 5
ifneq ($(strip $(ADAPT_BATCHES)),$(wordlist 1,$(words $(ADAPT_BATCHES)),1 2 3 4 5 6 7 8 9 10 11 12))
$(error ADAPT_BATCHES = "$(ADAPT_BATCHES)": must count 1, 2, ... (at most 12 batches))
endif
adapt_store   = $(PIPE)/db/$(DB)_adaptive_$(1).h5
# the stores batch k learns from: $(STORE) and batches 1 ... k-1 (word k of "0 1 2 ..." is k-1)
adapt_from    = $(strip $(STORE) $(foreach b,$(wordlist 2,$(1),0 $(ADAPT_BATCHES)),$(call adapt_store,$(b))))
ADAPT_STORES := $(foreach b,$(ADAPT_BATCHES),$(call adapt_store,$(b)))
ADAPT_SPECS  := $(ADAPT_BATCHES:%=$(PIPE)/db/adaptive_%/spec.toml)

.SECONDEXPANSION:
$(PIPE)/db/adaptive_%/spec.toml: $$(addsuffix .provenance.json,$$(call adapt_from,$$*)) $(DB_SPEC) | $(STAMP)
	$(PIPELINE) adaptive-batch $* --template $(DB_SPEC) --database $(call adapt_from,$*) --n $(N_ADAPT) --reuse $(DB_COMMITTED)/adaptive_$* --out $(@D)
$(PIPE)/db/$(DB)_adaptive_%.h5.provenance.json: $(PIPE)/db/adaptive_%/spec.toml | $(STAMP)
	$(PIPELINE) store $< --out $(call adapt_store,$*) --resume-from $(DB_COMMITTED) -j $(DB_JOBS)

# 4. fragmentation models on the space-filling and the adaptive stores: the resample options chosen first by
# cross-validation on the training stores alone (resumes by fold); the held-out stores only report
TRAIN_STORES := $(STORE) $(ADAPT_STORES)
RESAMPLE_OPTIONS := $(MODELS)/select/options.json
SELECT_JOBS  := $(DB_JOBS)
$(RESAMPLE_OPTIONS): $(TRAIN_STORES:%=%.provenance.json) | $(STAMP)
	$(PY) -m fragmentation select --database $(TRAIN_STORES) --out $(@D) --jobs $(SELECT_JOBS) && $(PIPELINE) stamp $@ --inputs $(TRAIN_STORES) --command "fragmentation select"
$(MODELS)/resample.joblib.provenance.json: $(TRAIN_STORES:%=%.provenance.json) $(TEST_STORES:%=%.provenance.json) $(RESAMPLE_OPTIONS) | $(STAMP)
	$(PY) -m fragmentation train --database $(TRAIN_STORES) --test-database $(TEST_STORES) --out $(MODELS) --interp-scattered --resample-options $(RESAMPLE_OPTIONS) && $(PIPELINE) stamp $(MODELS)/resample.joblib --inputs $(TRAIN_STORES) $(TEST_STORES) $(RESAMPLE_OPTIONS) --command "fragmentation train --resample-options"

# 5. the quarry scene (rasters, quarry_intact.toml, then quarry_fragmentation.toml, which stands for the whole
# scene), run configurations with the calibrated material, rockfall runs and the comparison
SCENE_MADE := $(SCENE)/quarry_fragmentation.toml
$(SCENE_MADE): rockfall/scenes/quarry.toml | $(STAMP)
	$(PY) -m rockfall scene $(SCENE)
$(MAPS)/quarry_with.toml: $(SCENE_MADE) $(CAL_RESULTS)/$(MAP_MATERIAL)/result.json $(MODELS)/resample.joblib.provenance.json | $(STAMP)
	$(PIPELINE) map-config --scene-config $< --calibration $(CAL_RESULTS)/$(MAP_MATERIAL)/result.json --model $(MODELS)/resample.joblib --spec $(DB_SPEC) --out $@
$(MAPS)/%/summary.json: $(MAPS)/%.toml | $(STAMP)
	$(PY) -m rockfall run $< --out $(@D) && $(PIPELINE) stamp $@ --inputs $< --command "rockfall run $<"
$(MAPS)/quarry_without/summary.json: $(SCENE_MADE) | $(STAMP)
	$(PY) -m rockfall run $(SCENE)/quarry_intact.toml --out $(@D) && $(PIPELINE) stamp $@ --inputs $(SCENE)/quarry_intact.toml --command "rockfall run $(SCENE)/quarry_intact.toml"
$(MAPS)/comparison/comparison.json: $(MAPS)/quarry_without/summary.json $(MAPS)/quarry_with/summary.json | $(STAMP)
	$(PY) -m rockfall compare $(MAPS)/quarry_without $(MAPS)/quarry_with $(@D) --dtm $(SCENE)/dtm.asc && $(PIPELINE) stamp $@ --inputs $^ --command "rockfall compare"

# named here, so make keeps them (they are not intermediate files)
materials: $(MATERIALS:%=$(MATERIAL_AT)/%.toml)
calibrations: $(MATERIALS:%=$(CAL_RESULTS)/%/result.json)
# the granite of Table 3-2 alone (database resolution, warm start, resumable)
calibrate-granite: $(CAL_RESULTS)/granite/result.json
database: $(STORE).provenance.json $(TEST_STORES:%=%.provenance.json) adaptive
adaptive: $(ADAPT_SPECS) $(ADAPT_STORES:%=%.provenance.json)
models: $(MODELS)/resample.joblib.provenance.json
# the demo's model (committed, $(dir $(MODEL))) from the pipeline's: the resample model, its held-out report,
# the cross-validated choice of its options and, when `make learning-curve` has completed it, the learning curve;
# then `make readme-figures`
demo-model: models
	$(PIPELINE) publish-model $(MODELS) --to $(dir $(MODEL)) --learning-curve $(LEARNING_CURVE)
# error against training impacts: space-filling prefixes against pool-based adaptive batches
# (fragmentation/learning_pool.py), and the real design stage's rows: the Sobol store, then each DEM batch more.
# The target is the sidecar written when the curve is complete: the JSON is rewritten after each trained size, so
# a killed run leaves it partial (and resumes from it), and make must neither take it as made nor delete it
LEARNING_CURVE := $(MODELS)/learning_curve/learning_curve_real.json
learning-curve: $(LEARNING_CURVE).provenance.json
$(LEARNING_CURVE).provenance.json: $(addsuffix .provenance.json,$(STORE) $(TEST_STORES) $(ADAPT_STORES)) | $(STAMP)
	$(PY) -m fragmentation learning-curve --pool $(STORE) --test-database $(TEST_STORES) --batches $(ADAPT_STORES) --out $(@D) && $(PIPELINE) stamp $(LEARNING_CURVE) --inputs $(STORE) $(TEST_STORES) $(ADAPT_STORES) --command "fragmentation learning-curve --batches"
maps: $(MAPS)/comparison/comparison.json

# What a `make maps` would run now, without running it.
pipeline-status:
	@$(MAKE) --no-print-directory -n maps | grep -E "python|yade|is missing" || echo "maps: up to date"

# ---------------------------------------------------------------------------------------------------------
# The reference's case studies (CASE_STUDIES.md); parameters in cases/<case>.toml, results in out/cases/<case>/.
# Finished impacts are kept, so a killed case resumes. Materials: the calibration results when they exist at the
# case's resolution, otherwise the reference's micro-parameters, flagged as not calibrated in every output.
CASES_OUT := out/cases
case-california case-rossing case-argyle: case-%: setup
	$(PY) -m cases $* cases/$*.toml --out $(CASES_OUT)/$*
# California's fragmentation model is the demo's, committed (cases/california.toml; `make demo-model` refreshes it
# from the pipeline's, then run the case again)
case-california: $(MODEL)

cases: case-california case-rossing case-argyle
