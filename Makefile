# The two commands a user types on a fresh machine: `make demo` and `make test`.
# Each target creates .venv and installs the pinned dependencies on first use (stamp file).

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# Single-threaded BLAS/XLA pools fight less with the two cores of these machines.
export XLA_FLAGS ?= --xla_cpu_multi_thread_eigen=true
export PYTHONHASHSEED := 0

.PHONY: demo test bench lint clean venv elas

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/vehrecon demo --out demo_out

test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider tests; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

bench: $(STAMP)
	$(BIN)/vehrecon bench --json docs/benchmarks.json

lint: $(STAMP)
	$(BIN)/ruff check vehrecon_jax tests experiments
	$(BIN)/ruff format --check vehrecon_jax tests experiments

# ELAS (pyelas, GPLv3) compiles against numpy's headers, which its build does not find alone.
elas: $(STAMP)
	CPATH=$$($(BIN)/python -c 'import numpy; print(numpy.get_include())') \
	  $(BIN)/python -m pip install -c constraints.txt -e '.[elas]'

clean:
	rm -rf $(VENV) demo_out .pytest_cache
