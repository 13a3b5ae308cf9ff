# Two entry points for a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
FMU := fmus/build/human_motion.fmu
FMU_SRC := $(wildcard fmus/human_motion/*.c fmus/human_motion/*.h fmus/human_motion/*.xml)
export XDG_CONFIG_HOME ?= $(CURDIR)/.venv/xdg

.PHONY: setup run test lint bench fmu clean constraints

setup: $(STAMP) $(if $(wildcard fmus/build.py),$(FMU))

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q -c constraints.txt -e '.[dev]'
	-$(BIN)/rerun analytics disable >/dev/null 2>&1
	touch $(STAMP)

$(FMU): $(STAMP) $(FMU_SRC) fmus/build.py
	$(BIN)/python fmus/build.py

fmu: $(FMU)

run: setup
	$(BIN)/twin run --scenario hdd --planner greedy-v1

# The suite also covers the optional Ray backend of `twin experiment`: install that extra too.
TEST_STAMP := $(VENV)/.installed-test
$(TEST_STAMP): $(STAMP)
	$(BIN)/pip install -q -c constraints.txt -e '.[dev,ray]'
	touch $(TEST_STAMP)

# PYTEST_ARGS: e.g. -m "not container" (.ci/run runs the container tests in a stage of their own).
PYTEST_ARGS ?=
test: setup $(TEST_STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

lint: setup
	$(BIN)/ruff check twin planner drivers tests fmus

bench: setup
	$(BIN)/twin bench --all

constraints:
	$(BIN)/pip freeze --exclude-editable | sed -e 's/^torch==.*/torch==2.13.0/' > constraints.txt

clean:
	rm -rf fmus/build
