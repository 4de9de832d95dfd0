# Two commands on a fresh clone: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo demo-all test test-all lint docs bench ochre validate-ochre clean

# --no-compile: pip does not byte-compile every installed package (37 s -> 20 s here); Python
# compiles what it imports, once.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet --no-compile -e '.[dev]'
	touch $(STAMP)

# The scenarios the registry marks for the demo (jaxheat.scenarios), each with its demo recipe.
demo: $(STAMP)
	$(BIN)/jaxheat reproduce --demo

# Every registered scenario's full recipe, and how long each took.
demo-all: $(STAMP)
	$(BIN)/jaxheat reproduce --all

# Two workers: the machine has two cores; a worker that runs out of tests takes some of the
# other's, so the run does not end on one long tail (tests/README.md says what is where).
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist worksteal

# ruff: the rules and line length in pyproject.toml ([tool.ruff]); CI runs this beside make test.
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The documentation site (docs/, mkdocs.yml) into build/site; --strict: a broken link or reference fails.
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet --no-compile -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

test-all: $(STAMP)
	JAXHEAT_HYPOTHESIS=full $(BIN)/python -m pytest -q -n 2 --dist worksteal -m ""

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

# NREL's OCHRE in a venv of its own (it pins NumPy 1.x, which jax does not take), for
# bench/validate_ochre.py; never in .venv.
OCHRE_VENV := .venv-ochre
$(OCHRE_VENV)/.installed:
	test -x $(OCHRE_VENV)/bin/python || $(PYTHON) -m venv $(OCHRE_VENV)
	$(OCHRE_VENV)/bin/python -m pip install --quiet 'ochre-nrel==0.9.2' 'pyarrow<19'
	touch $@

ochre: $(OCHRE_VENV)/.installed

validate-ochre: $(STAMP) ochre
	$(BIN)/python bench/validate_ochre.py --ochre-python $(OCHRE_VENV)/bin/python

clean:
	rm -rf $(VENV) $(OCHRE_VENV) results runs build .pytest_cache .hypothesis .jax_cache
