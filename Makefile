# Two set-up commands (see README "Quick start"): `make demo` and `make test`.
# Both create .venv on first use. On CPU-only machines the install is constrained to the
# CPU build of torch (constraints-cpu.txt); set CONSTRAINTS= to install normally (GPU users).
PYTHON ?= python3
VENV ?= .venv
CONSTRAINTS ?= -c constraints-cpu.txt
BIN := $(VENV)/bin
export WARP_CACHE_PATH ?= $(CURDIR)/.warp_cache
export MPLBACKEND ?= Agg

.PHONY: install demo test test-slow bench

$(VENV)/.installed: pyproject.toml constraints-cpu.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(CONSTRAINTS) -e ".[dev]"
	touch $@

install: $(VENV)/.installed

demo: install
	$(BIN)/softact retarget demos/power_grasp_cylinder.npz -o runs/demo/power_grasp_cylinder.retarget.npz --plot runs/demo/power_grasp_cylinder.png

test: install
	$(BIN)/python -m pytest -q

test-slow: install
	$(BIN)/python -m pytest -q -m slow

bench: install
	$(BIN)/python benchmarks/bench_retarget.py
