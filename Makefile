# Every target creates and reuses .venv itself; rerunning is cheap (a stamp tracks pyproject.toml).
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export PIP_DISABLE_PIP_VERSION_CHECK=1

.PHONY: install test lint demo benchmark bench-filter bench-world galleries checkpoints table-styles figures clean

$(BIN)/python:
	$(PY) -m venv $(VENV)

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[test,dev,notebooks]'
	touch $(STAMP)

install: $(STAMP)

# the optional extras the tests also cover: Ray (wag embed/run --ray) and FAISS (wag-ivf)
EXTRAS := $(VENV)/.installed-extras
$(EXTRAS): $(STAMP)
	$(BIN)/pip install -q -e '.[test,dev,notebooks,distributed,scale]'
	touch $(EXTRAS)

## make lint: `ruff check` (line length 100, E501 on) and `ruff format --check` (nothing rewritten)
lint: $(STAMP)
	$(BIN)/ruff check wag tests $(wildcard benchmarks)
	$(BIN)/ruff format --check wag tests $(wildcard benchmarks)

## make test: install with the test extras (and Ray and FAISS), run ruff and the whole pytest suite
## (the README's test command)
test: $(EXTRAS) lint
	$(BIN)/python -m pytest

## make demo: the main job on the built-in defaults
demo: $(STAMP)
	$(BIN)/wag demo

benchmark: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

## make bench-filter: similarity kernel vs the memory read bound, 100k-particle filter step, 150-step run
bench-filter: $(STAMP)
	$(BIN)/python benchmarks/bench_filter.py

## make bench-world: the synthetic world's speed bounds (whole Chicago tile database, panoramas, memory)
bench-world: $(STAMP)
	$(BIN)/python benchmarks/bench_world.py

## make galleries: the reference world galleries docs/gallery_<preset>.png (Singapore, Chicago and the
## three training styles manhattan, seattle, sanfrancisco)
galleries: $(STAMP)
	$(BIN)/wag world gallery singapore -o docs/gallery_singapore.png
	$(BIN)/wag world gallery chicago -o docs/gallery_chicago.png
	$(BIN)/wag world gallery manhattan -o docs/gallery_manhattan.png
	$(BIN)/wag world gallery seattle -o docs/gallery_seattle.png
	$(BIN)/wag world gallery sanfrancisco -o docs/gallery_sanfrancisco.png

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

## make table-styles: VIGOR's same-area and cross-area table of the shipped networks on every
## style and Singapore (docs/vigor_protocols.md; about 6 minutes)
table-styles: $(STAMP)
	$(BIN)/wag eval-styles baseline trinomial multi-baseline multi-trinomial cross-baseline cross-trinomial --json $(CKPT_RUNS)/styles.json --markdown docs/vigor_protocols.md

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
