# Quick start: `make demo` (main job) and `make test` (test suite). Only python3 is needed:
# the first run creates .venv and installs pendulab with its dependencies into it. The demo
# installs what pendulab needs to run, the tests add their own extras (pytest, Playwright, mkdocs, ...).
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
TEST_STAMP := $(VENV)/.test-stamp

.PHONY: demo test test-slow test-all bench docs derivations clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e .
	touch $(STAMP)

$(TEST_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[test]'
	touch $(TEST_STAMP)

demo: $(STAMP)
	$(BIN)/pendulab demo

test: $(TEST_STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal

test-slow: $(TEST_STAMP)
	$(BIN)/python -m pytest -q -n auto --dist worksteal -m slow

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[bench]'
	$(BIN)/pendulab bench

derivations: $(STAMP)  # after a change to a Python system or to the generator: the shipped derivations again
	$(BIN)/python -c "from pendulab.systems import write_derivations; [print('wrote', f) for f in write_derivations()]"

docs: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[docs]'
	$(BIN)/mkdocs build -d out/site

clean:
	rm -rf $(VENV) out build src/*.egg-info
