# Two entry points do all the set-up on a fresh machine:
#   make serve   build the virtualenv if needed, then serve on 127.0.0.1:8000 (in-process cache)
#   make test    build the virtualenv if needed, then run the default test suite
PY ?= python3
# Servers installed by apt-get (nginx) live in sbin, which a minimal PATH leaves out.
export PATH := $(PATH):/usr/sbin:/sbin
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: serve test test-all lint bench

$(STAMP): pyproject.toml
	bash scripts/ensure-python-venv.sh $(PY)
	test -x $(BIN)/pip || $(PY) -m venv --clear $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

serve: $(STAMP)
	$(BIN)/python -m app

test: $(STAMP)
	bash scripts/ensure-redis.sh
	bash scripts/ensure-nginx.sh
	bash scripts/ensure-chromium.sh
	bash scripts/ensure-java-npm.sh
	$(BIN)/python -m pytest

test-all: $(STAMP)
	bash scripts/ensure-redis.sh
	bash scripts/ensure-nginx.sh
	bash scripts/ensure-chromium.sh
	bash scripts/ensure-java-npm.sh
	$(BIN)/python -m pytest -m "slow or not slow"

lint: $(STAMP)
	$(BIN)/ruff check core app api_schemas tests bench
	$(BIN)/lint-imports
	$(BIN)/mypy core app api_schemas
	$(BIN)/hadolint Dockerfile

bench: $(STAMP)
	$(BIN)/python bench/verification.py
