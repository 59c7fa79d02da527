# brrt: the two commands a fresh machine needs are `make run` and `make test`.
VENV   := .venv
BIN    := $(VENV)/bin
PROFILE ?= default
export PATH := $(CURDIR)/$(BIN):$(PATH)

.PHONY: install run test test-slow lint params check-params bench clean

install:                      ## create .venv with pinned dependencies (idempotent)
	@bash scripts/install.sh

params: install               ## compose conf/ into params.yaml (PROFILE=tiny|default|paper)
	$(BIN)/python pipeline/compose_params.py profile=$(PROFILE)

check-params: install
	$(BIN)/python pipeline/compose_params.py --check

run: install                  ## the whole pipeline on params.yaml's profile (the default; `make params PROFILE=...` changes it)
	$(BIN)/dvc repro

test: install                 ## the fast default test suite
	$(BIN)/pytest -q

lint: install                 ## pyflakes checks and line length (ruff; pyproject.toml's [tool.ruff])
	$(BIN)/ruff check src pipeline benchmarks tests

test-slow: install            ## slow and end-to-end tests
	$(BIN)/pytest -q -m slow

bench: install                ## benchmarks; results land in reports/
	$(BIN)/python benchmarks/bench_voxel_grid.py

clean:
	rm -rf .pytest_cache
