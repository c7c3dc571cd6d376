# The two commands a new user runs: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
TSTAMP := $(VENV)/.installed-test
DEMO   := demo

.PHONY: demo test bench fuzz clean venv

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e .
	$(PY) -m compileall -q pipeline synthetic
	@touch $@

$(TSTAMP): pyproject.toml | $(PY)
	$(PY) -m pip install -q -e '.[test]'
	@touch $@ $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/sunshade synth $(DEMO) --seed 1 --sun-zenith 30
	$(VENV)/bin/sunshade solve $(DEMO)/lit.dng $(DEMO)/shadow.dng --sun-zenith 30 --truth $(DEMO)/truth.json

test: $(TSTAMP)
	$(PY) -m pytest -n 2 -q

bench: $(TSTAMP)
	$(PY) -m compileall -q pipeline synthetic  # installed code has bytecode; the floor's numpy and rawpy do
	$(PY) benchmarks/run.py

fuzz: $(TSTAMP)
	$(PY) tools/fuzz.py --seconds 600

clean:
	rm -rf $(VENV) $(DEMO) build *.egg-info .pytest_cache .hypothesis
