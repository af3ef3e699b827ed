# The two commands of the README:  make demo   |   make test   (and the quick tier: make test-fast)
# Both bootstrap .venv from requirements.txt (pinned, PyPI) when it is missing or stale.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.kiro-installed
PKG_SOURCES := $(shell find kiro_hydraulic config launch urdf -type f -not -name '*.pyc' 2>/dev/null) \
               setup.py setup.cfg package.xml resource/kiro_hydraulic

export PIP_DISABLE_PIP_VERSION_CHECK := 1
export PYTHONDONTWRITEBYTECODE :=
# OpenBLAS threads fight the 1 kHz loops on a 2-core machine.
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1

.PHONY: demo test test-fast lint bench readme clean venv

venv: $(STAMP)

$(VENV)/.deps-installed: requirements.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade "pip==24.3.1" "setuptools==75.6.0" "wheel==0.45.1"
	$(PY) -m pip install -q -r requirements.txt
	@touch $@

# after a reinstall, drop the compiled-kernel caches of earlier sources (kiro_hydraulic/model/__init__.py)
PRUNE_KERNELS := import shutil; from kiro_hydraulic.model import kernel_cache_dir; d = kernel_cache_dir(); \
	[shutil.rmtree(p) for p in (d.parent.iterdir() if d.parent.is_dir() else ()) if p != d]; \
	[f.unlink() for s in ("model", "control") for f in (d.parents[2] / s / "__pycache__").glob("*.nb[ic]")]

$(STAMP): $(VENV)/.deps-installed $(PKG_SOURCES)
	@rm -rf build  # setuptools would copy a deleted or moved module from an old build/lib into the wheel
	$(PY) -m pip install -q --no-deps --force-reinstall .
	@cd / && env -u NUMBA_CACHE_DIR $(abspath $(PY)) -c '$(PRUNE_KERNELS)'
	@# compile the engine's kernels now (~30 s of CPU once per source change), as the tests and nodes of this
	@# checkout load them: from the source tree, as `python -m` in it imports kiro_hydraulic
	@for c in tank conventional; do $(PY) -m kiro_hydraulic.cli.main sim --duration 0.01 --quiet --controller $$c \
		> /dev/null || exit 1; done
	@touch $@

demo: $(STAMP)
	$(VENV)/bin/kiro demo

# pytest exit 5 = no test collected: a failure, not a pass (a broken collection must not look green)
define run_pytest
	@set +e; $(PY) -m pytest -q $(1) test; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make $@: pytest collected no tests -- treating as a failure"; exit 1; fi; \
	exit $$rc
endef

test: $(STAMP)
	$(PY) -m ruff check kiro_hydraulic launch test bench tools
	$(call run_pytest,)

# pure maths, engine, bags, CLI: no ROS node process (markers in pyproject.toml, guard in test/conftest.py)
test-fast: $(STAMP)
	$(PY) -m ruff check kiro_hydraulic launch test bench tools
	$(call run_pytest,-m "not graph and not slow")

lint: $(STAMP)
	$(PY) -m ruff check kiro_hydraulic launch test bench tools

readme: $(STAMP)
	$(PY) tools/readme_tables.py

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info kiro_hydraulic/__pycache__/kernels
