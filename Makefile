# Two entry points for a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
FMU := fmus/build/human_motion.fmu
FMU_SRC := $(wildcard fmus/human_motion/*.c fmus/human_motion/*.h fmus/human_motion/*.xml)
export XDG_CONFIG_HOME ?= $(CURDIR)/.venv/xdg

.PHONY: setup run test lint bench soak soak-lookahead equivalence fmu clean constraints fuzz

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

# The fuzz harness over the scenario, sweep and plan readers, the FDSP state file and the CAN codec. `make test`
# runs it with 60 examples per target; this runs FUZZ_EXAMPLES (default 20 000) per target.
FUZZ_EXAMPLES ?= 20000
fuzz: setup
	HRC_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest tests/fuzz -q -p no:cacheprovider

bench: setup
	$(BIN)/twin bench --all

# Every planner on generated products, in the evaluator and the twin (long; not part of `make test`).
SOAK_ARGS ?= --products 200 --seeds 2 --twin-products 30 -j 2
soak: setup
	$(BIN)/python benchmarks/soak.py $(SOAK_ARGS)

# lookahead-v1 against rhc-v1 and greedy-v1 in the twin on 30 generated products (long: tens of minutes).
LOOKAHEAD_SOAK_ARGS ?= --products 30 --workers 2
soak-lookahead: setup
	$(BIN)/python benchmarks/lookahead_soak.py $(LOOKAHEAD_SOAK_ARGS)

# The event-driven master against --lockstep on every shipped scenario with greedy-v1 and rhc-v1 (a table).
equivalence: setup
	$(BIN)/python benchmarks/equivalence.py --out logs/bench/equivalence.json

constraints:
	$(BIN)/pip freeze --exclude-editable | sed -e 's/^torch==.*/torch==2.13.0/' > constraints.txt

clean:
	rm -rf fmus/build
