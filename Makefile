# The two set-up commands of the README:
#   make demo   - system packages, virtual environment, install, then the main job (v2v demo)
#   make test   - the same set-up, then the whole test suite
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
OUT    ?= out/demo

.PHONY: setup demo test bench clean system

system:
	@sh deploy/setup-system.sh

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python 3.11+ needed (found %s)" % sys.version.split()[0])'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,bench]'
	@touch $(STAMP)

setup: system $(STAMP)

demo: setup
	$(BIN)/v2v demo --out $(OUT)

test: setup
	$(BIN)/python -m pytest -q

bench: setup
	$(BIN)/v2v bench codec
	$(BIN)/v2v bench fdii
	$(BIN)/v2v bench mpc
	$(BIN)/v2v bench harness

clean:
	rm -rf $(VENV) out .pytest_cache .hypothesis
