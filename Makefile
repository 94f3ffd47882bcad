# Two entry points (README quick start): `make demo` and `make test`.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
DEMO    := runs/demo

.PHONY: demo test bench lint system-deps clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The paper's experiment on the simulated board: all five controllers, Table V, figures.
demo: $(STAMP)
	rm -rf $(DEMO)
	$(BIN)/hil table --out $(DEMO)
	$(BIN)/hil plot $(DEMO)/*/ --out $(DEMO)/figures > /dev/null
	@echo "figures in $(DEMO)/figures (compare-*.png), one folder per run in $(DEMO)"

# ngspice, the ARM toolchain and QEMU come from Debian; without them (or without root)
# the tests that need them skip and say why.
system-deps:
	@bash .ci/system-deps.sh

test: $(STAMP) system-deps
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -ra

bench: $(STAMP)
	$(BIN)/python -m benchmarks

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf $(VENV) runs firmware/build
