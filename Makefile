# The README's two commands, each setting up .venv from PyPI on a fresh clone:
#   make demo [ARGS="..."]          the main job (crawler_demo)
#   make test [PYTEST_ARGS="..."]   the whole test suite (pytest.ini: testpaths = test); PYTEST_ARGS
#                                   may narrow it, e.g. PYTEST_ARGS="test/packaging -x"
# and `make bench` (every benchmarks/*.py), `make venv` (only the set-up);
#   make test-loaded [PYTEST_ARGS="..."]  the suite with two busy loops beside it (a machine
#                                   about 3x slower: what the robot's shared cores look like)
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
ARGS ?=
PYTEST_ARGS ?=

# DDS stays on this machine for every target (nodes, tests, demo, benchmarks).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
# The ROS wheels install an ament prefix (share/ament_index) into the venv; ament_index_python
# finds it, and this package's share directory, only through AMENT_PREFIX_PATH.
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))

# Re-installs only when what it installs from changes; otherwise `make venv` does nothing.
STAMP := $(VENV)/.crawler_sm_adrc-installed

.PHONY: venv demo test test-loaded bench clean-venv

venv: $(STAMP)

# Editable install: core/resources.py then finds config/ in this checkout, and edits to the code
# need no reinstall (a new console script in setup.py re-runs this rule).
$(STAMP): requirements-dev.txt setup.py setup.cfg pyproject.toml package.xml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -r requirements-dev.txt
	$(VENV)/bin/python -m pip install -e '.[tools]'
	touch $@

demo: $(STAMP)
	$(VENV)/bin/crawler_demo $(ARGS)

test: $(STAMP)
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

# The busy loops are this recipe's own children, ended by pid when pytest ends (pass or fail).
test-loaded: $(STAMP)
	@$(VENV)/bin/python -c "import time;t=time.perf_counter();sum(range(10_000_000));print(f'machine speed (quiet): {time.perf_counter()-t:.2f} s')"
	@$(VENV)/bin/python -c 'while True: pass' & b1=$$!; \
	$(VENV)/bin/python -c 'while True: pass' & b2=$$!; \
	trap 'kill $$b1 $$b2 2>/dev/null' EXIT; sleep 1; \
	$(VENV)/bin/python -c "import time;t=time.perf_counter();sum(range(10_000_000));print(f'machine speed (two busy loops): {time.perf_counter()-t:.2f} s')"; \
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

bench: $(STAMP)
	@shopt -s nullglob; files=(benchmarks/*.py); \
	if [ $${#files[@]} -eq 0 ]; then echo "no benchmarks in benchmarks/"; fi; \
	for f in "$${files[@]}"; do echo "== $$f"; $(VENV)/bin/python "$$f" || exit 1; done

clean-venv:
	rm -rf $(VENV)
