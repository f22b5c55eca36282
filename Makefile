# Two entry points: `make demo` and `make test`. Both build the local venv on first use, with the
# versions CI tested (constraints.txt; `make constraints` rewrites it from the venv).
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: demo test lint system-deps constraints

$(VENV)/.base: pyproject.toml constraints.txt
	@$(MAKE) --no-print-directory system-deps
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet --constraint constraints.txt -e .
	touch $@

$(VENV)/.test: $(VENV)/.base
	$(PY) -m pip install --quiet --constraint constraints.txt -e '.[test]'
	touch $@

# Debian's PoCL measured 282 vs 36 GFLOP/s against the pip wheel here; install it where we can.
system-deps:
	@if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && ! dpkg -s pocl-opencl-icd >/dev/null 2>&1; then \
		(apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq pocl-opencl-icd >/dev/null) \
		|| echo "note: could not install Debian's pocl-opencl-icd; using the pip PoCL wheel only"; \
	fi

demo: $(VENV)/.base
	$(VENV)/bin/station demo --out out/demo

test: $(VENV)/.test
	$(PY) -m pytest -q

# ruff (rules and formatting), mypy (pyproject's [tool.mypy]) and the import-linter layer contract.
lint: $(VENV)/.test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/lint-imports

# Rewrite constraints.txt from the test venv after a tested upgrade (then run `make test`).
constraints: $(VENV)/.test
	$(PY) -m pip freeze --exclude-editable | grep -v '^station==' > constraints.txt
