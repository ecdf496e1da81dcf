# Every target creates and reuses .venv itself; rerunning is cheap (a stamp tracks pyproject.toml).
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export PIP_DISABLE_PIP_VERSION_CHECK=1

.PHONY: install test test-avx2 test-v2 lint docs demo benchmark bench-filter bench-world soak galleries checkpoints fine-checkpoint table-styles table-styles-pose figures clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[test,dev,notebooks]'
	touch $(STAMP)

install: $(STAMP)

# the optional extras the tests also cover: Ray (wag embed/run --ray), FAISS (wag-ivf) and the
# documentation site's tools (tests/test_docs_site.py)
EXTRAS := $(VENV)/.installed-extras
$(EXTRAS): $(STAMP)
	$(BIN)/pip install -q -e '.[test,dev,notebooks,distributed,scale,docs]'
	touch $(EXTRAS)

# the documentation site's tools only (mkdocs-material, mkdocstrings, mkdocs-jupyter)
DOCS := $(VENV)/.installed-docs
$(DOCS): $(STAMP)
	$(BIN)/pip install -q -e '.[notebooks,docs]'
	touch $(DOCS)

## make lint: `ruff check` (line length 100, E501 on) and `ruff format --check` (nothing rewritten)
## of wag, the tests, the benchmarks and the site's scripts (docs/*.py, docs/reference/*.py)
DOCS_PY := $(wildcard docs/*.py docs/reference/*.py)
lint: $(STAMP)
	$(BIN)/ruff check wag tests $(wildcard benchmarks) $(DOCS_PY)
	$(BIN)/ruff format --check wag tests $(wildcard benchmarks) $(DOCS_PY)

## make test: install with the test extras (and Ray and FAISS), run ruff and the whole pytest suite
## (the README's test command)
test: $(EXTRAS) lint
	$(BIN)/python -m pytest

## make test-avx2: the whole suite again with the vector units of an x86-64 CPU without AVX-512
## (AVX2 and FMA, as on AMD before Zen 4 and Intel before Skylake-SP): AVX-512 off in numpy, torch
## (ATen), MKL, oneDNN, fbgemm and OpenBLAS (glibc's maths library has no AVX-512 code). On a CPU
## without AVX-512 it is the same as `make test`; .ci/run runs it on every CPU, so a digest,
## tolerance or fast path that holds only with AVX-512 fails there.
ISA_AVX2 := NPY_DISABLE_CPU_FEATURES="X86_V4 AVX512_ICL AVX512_SPR" ATEN_CPU_CAPABILITY=avx2 \
	MKL_ENABLE_INSTRUCTIONS=AVX2 ONEDNN_MAX_CPU_ISA=AVX2 FBGEMM_ENABLE_INSTRUCTIONS=AVX2 \
	OPENBLAS_CORETYPE=Haswell
test-avx2: $(EXTRAS)
	$(ISA_AVX2) $(BIN)/python -m pytest

## make test-v2: the numeric tests with x86-64-v2 vector units (SSE4.2, no AVX, no FMA) in numpy,
## torch, MKL, OpenBLAS and oneDNN, and fbgemm's AVX2 code as on any CPU without AVX-512 VNNI: the
## similarity kernels, the filters (the pose filter too), retrieval, losses, geometry, the
## approximate max(s), Ray, headings and the pose network's one-pass headings; then the portable
## maths, the world digests and the camera renders with glibc's maths library limited to x86-64-v2
## as well (its non-FMA exp, log, sin: numpy's random distributions call them). About 2 minutes.
ISA_V2 := NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX512_ICL AVX512_SPR" ATEN_CPU_CAPABILITY=default \
	MKL_ENABLE_INSTRUCTIONS=SSE4_2 OPENBLAS_CORETYPE=Nehalem ONEDNN_MAX_CPU_ISA=SSE41 \
	FBGEMM_ENABLE_INSTRUCTIONS=AVX2
GLIBC_V2 := GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX512F,-AVX512VL,-AVX512BW,-AVX512DQ,-AVX2,-FMA,-FMA4,-AVX,-BMI2
V2_TESTS := tests/test_similarity.py tests/test_filter*.py tests/test_retrieval.py tests/test_losses.py \
	tests/test_geo.py tests/test_maxsearch.py tests/test_distributed.py tests/test_routes_heading.py \
	tests/test_nn_pose.py::test_rotating_the_tile_a_quarter_turn_shifts_the_bins_by_a_quarter \
	tests/test_nn_pose.py::test_one_pass_equals_a_pass_per_heading_on_rolled_polar_maps \
	tests/test_nn_pose.py::test_pose_labels_match_a_loop tests/test_nn_pose.py::test_pose_retrieval_numbers
test-v2: $(EXTRAS)
	$(ISA_V2) $(BIN)/python -m pytest -q $(V2_TESTS)
	$(ISA_V2) $(GLIBC_V2) $(BIN)/python -m pytest -q tests/test_pmath.py tests/test_world_camera.py \
		"tests/test_world_render.py::test_manifest_digests_match_the_generator"

## make docs: the documentation site, offline, into site/ (mkdocs build --strict: a broken link, a
## missing page or a failed API reference fails). docs/build_site.py stages docs/ in build/docs-src/
## with the generated reference pages (API, CLI, configuration) and the notebooks executed in quick
## mode (or the full-mode copies `make figures` left in reports/notebooks/); an unchanged notebook
## is not executed again. DOCS_ARGS="--notebooks skip" for a quick draft
DOCS_ARGS ?=
docs: $(DOCS)
	$(BIN)/python docs/build_site.py $(DOCS_ARGS)

## make demo: the main job on the built-in defaults
demo: $(STAMP)
	$(BIN)/wag demo

## make benchmark: every benchmark; writes docs/benchmarks.md (about 20 minutes on 2 cores;
## `benchmarks/run_all.py --quick` for the quick forms, `benchmarks/bench_X.py` refreshes one section)
benchmark: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

## make bench-filter: similarity kernel vs the memory read bound, 100k-particle filter step, 150-step run
bench-filter: $(STAMP)
	$(BIN)/python benchmarks/bench_filter.py

## make bench-world: the synthetic world's speed bounds (whole Chicago tile database, panoramas, memory)
bench-world: $(STAMP)
	$(BIN)/python benchmarks/bench_world.py

## make soak: 10,000 steps of a Chicago drive through `wag localize` as fast as it goes, then 20 minutes
## of --realtime: latency percentiles over time, memory, lost episodes (runs/bench/soak/; QUICK=1: 300 steps)
soak: $(STAMP)
	$(BIN)/python benchmarks/bench_soak.py $(if $(QUICK),--quick)

## make galleries: the reference world galleries docs/gallery_<preset>.png (Singapore, Chicago and the
## three training styles manhattan, seattle, sanfrancisco), then their checksums in the manifest lock
galleries: $(STAMP)
	$(BIN)/wag world gallery singapore -o docs/gallery_singapore.png
	$(BIN)/wag world gallery chicago -o docs/gallery_chicago.png
	$(BIN)/wag world gallery manhattan -o docs/gallery_manhattan.png
	$(BIN)/wag world gallery seattle -o docs/gallery_seattle.png
	$(BIN)/wag world gallery sanfrancisco -o docs/gallery_sanfrancisco.png
	$(BIN)/wag data lock reference-galleries

## make figures: every figure and table of the paper in full mode (figures and tables in reports/,
## executed notebooks in reports/notebooks/); finished runs under runs/ are reused, missing ones are made
figures: $(STAMP)
	$(BIN)/wag figures -o reports --runs-dir runs --notebooks

## make checkpoints: train the shipped networks on the training worlds (Chicago seeds 1000-1031;
## never an experiment world): baseline (binomial), trinomial (WAG), and the loss ablation's triplet
## and InfoNCE; fit the measurement models on the validation worlds (seeds 1900-1901), record them
## and the manifest entries, and print the retrieval table on the unseen default world (rerun to
## resume; CKPT_RUNS holds the training runs)
## (about 70 minutes on 2 shared cores; one torch thread: two stall each other on 2 busy cores)
##
## make checkpoints STYLES=manhattan,seattle,sanfrancisco,chicago NAME=multi: the multi-style pair
## instead (issue 13), NAME-baseline and NAME-trinomial, trained on worlds SEEDS (default
## 1000-1015) of each style and validated on world 1900 of each (wag train --styles); then their
## measurement fits, VIGOR's protocol table of the pair on every style and Singapore
## (wag eval-styles) and their manifest entries. The cross-area pair: STYLES=manhattan,seattle
## SEEDS=1000-1007 NAME=cross. About 45 minutes for four styles, 11 for the cross-area pair, on 2
## shared cores.
CKPT_RUNS ?= runs/train
CKPT      := wag/checkpoints
TRAIN     := $(BIN)/wag train --set threads=1
STYLES    ?=
NAME      ?= multi
SEEDS     ?=
STYLE_SET := --styles $(STYLES) $(if $(strip $(SEEDS)),--world-seeds $(SEEDS))
ifneq ($(strip $(STYLES)),)
checkpoints: $(STAMP)
	$(TRAIN) baseline $(STYLE_SET) --out $(CKPT_RUNS)/$(NAME)-baseline --export $(CKPT)/$(NAME)-baseline.pt
	$(TRAIN) trinomial $(STYLE_SET) --out $(CKPT_RUNS)/$(NAME)-trinomial --set init=$(CKPT)/$(NAME)-baseline.pt --export $(CKPT)/$(NAME)-trinomial.pt
	$(BIN)/wag fit-measurement $(CKPT)/$(NAME)-baseline.pt $(CKPT)/$(NAME)-trinomial.pt --ship
	$(BIN)/wag eval-styles $(CKPT)/$(NAME)-baseline.pt $(CKPT)/$(NAME)-trinomial.pt --json $(CKPT_RUNS)/$(NAME)-styles.json
	$(BIN)/python -m wag.nn.manifest_entries --name $(NAME) --retrieval $(CKPT_RUNS)/$(NAME)-styles.json
else
checkpoints: $(STAMP)
	$(TRAIN) baseline --out $(CKPT_RUNS)/baseline --export $(CKPT)/baseline.pt
	$(TRAIN) trinomial --out $(CKPT_RUNS)/trinomial --set init=$(CKPT)/baseline.pt --export $(CKPT)/trinomial.pt
	$(TRAIN) triplet --out $(CKPT_RUNS)/triplet --set init=$(CKPT)/baseline.pt --export $(CKPT)/triplet.pt
	$(TRAIN) infonce --out $(CKPT_RUNS)/infonce --set init=$(CKPT)/baseline.pt --export $(CKPT)/infonce.pt
	$(BIN)/wag fit-measurement $(CKPT)/baseline.pt $(CKPT)/trinomial.pt --ship
	$(BIN)/wag eval-retrieval $(CKPT)/baseline.pt $(CKPT)/trinomial.pt $(CKPT)/triplet.pt $(CKPT)/infonce.pt --json $(CKPT_RUNS)/retrieval.json
	$(BIN)/python -m wag.nn.manifest_entries --retrieval $(CKPT_RUNS)/retrieval.json
endif

## make fine-checkpoint: Singapore's fine-stage network (issue 25): multi-baseline trained further
## with the triplet loss on worlds 1000-1015 of the four styles (the pairs of make checkpoints
## STYLES=... NAME=multi, cached), validated on world 1900 of each; its manifest entry. Its fine
## sigma is fitted on those validation worlds on first use (about 30 minutes on 2 shared cores)
fine-checkpoint: $(STAMP)
	$(TRAIN) triplet --styles manhattan,seattle,sanfrancisco,chicago --world-seeds 1000-1015 \
		--out $(CKPT_RUNS)/multi-triplet --set init=multi-baseline --export $(CKPT)/multi-triplet.pt
	$(BIN)/python -m wag.nn.manifest_entries --only multi-triplet

## make table-styles: VIGOR's same-area and cross-area table of the shipped networks on every
## style and Singapore (docs/vigor_protocols.md, its checksum in the manifest lock; about 6 minutes)
table-styles: $(STAMP)
	$(BIN)/wag eval-styles baseline trinomial multi-baseline multi-trinomial cross-baseline cross-trinomial --json $(CKPT_RUNS)/styles.json --markdown docs/vigor_protocols.md
	$(BIN)/wag data lock reference-styles

## make table-styles-pose: the same protocols for the pose-aware networks, the 90-degree one with
## its own camera, both with a 72-degree one (docs/vigor_protocols_pose*.md, their checksums in
## the manifest lock; about 5 minutes)
table-styles-pose: $(STAMP)
	$(BIN)/wag eval-styles rewag-fov90 --json $(CKPT_RUNS)/styles-pose.json --markdown docs/vigor_protocols_pose.md
	$(BIN)/wag eval-styles rewag-fov60-100-cross rewag-fov90 --camera fov72 \
		--json $(CKPT_RUNS)/styles-pose-cross.json --markdown docs/vigor_protocols_pose_cross.md
	$(BIN)/wag data lock reference-styles-pose

clean:
	rm -rf $(VENV) build site *.egg-info .pytest_cache .ruff_cache
