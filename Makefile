# The two commands a user types on a fresh machine: `make demo` and `make test`.
# Each target creates .venv and installs the pinned dependencies on first use (stamp file).

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
# Wider vectors: about +25% on the 3D term on these AVX-512 machines (docs/benchmarks.md).
export XLA_FLAGS ?= --xla_cpu_prefer_vector_width=512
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

# Two test processes, one file each at a time (files share session fixtures). Fresh clone on this
# 2-core machine, 2026-12-21: 17.6 -> 14.7 min under 25 % steal time in the morning; quiet in
# the afternoon, pytest 9.5-10.7 min, make test with the set-up 10.3-11.5 min.
test: $(STAMP)
	$(BIN)/python -m pytest -q -p no:cacheprovider -n 2 --dist loadfile tests; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "no tests collected"; exit 0; fi; exit $$rc

# The XLA_FLAGS in effect (default above) are recorded in docs/benchmarks.json.
bench: $(STAMP)
	$(BIN)/vehrecon bench --json docs/benchmarks.json --markdown docs/benchmarks.md --plots docs/bench

lint: $(STAMP)
	$(BIN)/ruff check vehrecon_jax tests experiments
	$(BIN)/ruff format --check vehrecon_jax tests experiments

# ELAS (pyelas, GPLv3) compiles against numpy's headers, which its build does not find alone.
elas: $(STAMP)
	CPATH=$$($(BIN)/python -c 'import numpy; print(numpy.get_include())') \
	  $(BIN)/python -m pip install -c constraints.txt -e '.[elas]'

clean:
	rm -rf $(VENV) demo_out .pytest_cache
