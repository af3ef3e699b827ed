# The two commands of the README:  make demo   |   make test
# Both bootstrap .venv from requirements.txt (pinned, PyPI) when it is missing or stale.

PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.kiro-installed
PKG_SOURCES := $(shell find kiro_hydraulic config launch scripts urdf -type f -not -name '*.pyc' 2>/dev/null) \
               setup.py setup.cfg package.xml resource/kiro_hydraulic

export PIP_DISABLE_PIP_VERSION_CHECK := 1
export PYTHONDONTWRITEBYTECODE :=
# OpenBLAS threads fight the 1 kHz loops on a 2-core machine.
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1

.PHONY: demo test lint bench clean venv

venv: $(STAMP)

$(VENV)/.deps-installed: requirements.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade "pip==24.3.1" "setuptools==75.6.0" "wheel==0.45.1"
	$(PY) -m pip install -q -r requirements.txt
	@touch $@

$(STAMP): $(VENV)/.deps-installed $(PKG_SOURCES)
	$(PY) -m pip install -q --no-deps --force-reinstall .
	@touch $@

demo: $(STAMP)
	$(VENV)/bin/kiro demo

test: $(STAMP)
	$(PY) -m ruff check kiro_hydraulic launch test bench
	@set +e; $(PY) -m pytest -q test; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests -- treating as a failure"; exit 1; fi; \
	exit $$rc

lint: $(STAMP)
	$(PY) -m ruff check kiro_hydraulic launch test bench

bench: $(STAMP)
	@for f in bench/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info
