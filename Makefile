# Two set-up-and-go targets for a fresh machine (Python 3.11, gcc, make):
#   make demo   the main job: the paper's observer design, then its Table 2 and figures
#   make test   the test suite (creates .venv, installs cosim-er-observer[test], ruff + pytest
#               on two workers)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# setuptools warns on every editable install of a package whose data folders are mapped into
# it (models/, fmu_src/) that same-named folders in the working directory could shadow it; the
# package is under src/ and no folder is named cosim, so the warning does not apply here.
EDITABLE := PYTHONWARNINGS="ignore:Editable installation"

.PHONY: demo test lint bench clean docs

# The distribution was called cosim before it became cosim-er-observer: a .venv made before
# the rename drops the old one (a no-op in a new .venv).
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	-$(BIN)/pip uninstall --quiet --yes cosim >/dev/null 2>&1
	$(EDITABLE) $(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/cosim design
	$(BIN)/cosim table2 --out results/table2

# The docs' generated parts, written again by the package: the README's figure
# (docs/test4_force.png) and the FMU reference pages (docs/fmus/, from the declarations).
docs: $(STAMP)
	$(BIN)/cosim run test4 --out results/docs
	cp results/docs/test4_force.png docs/test4_force.png
	$(BIN)/python -c "from cosim.fmu.pages import write_pages; write_pages('docs/fmus')"

# Two workers, each test file in one of them (its module fixtures built once): the session's
# FMUs and default designs are made once per worker; CI has two cores.
test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/python -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	for b in benchmarks/[a-z]*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) build dist results
