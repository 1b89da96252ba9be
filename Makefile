# Two commands on a fresh machine (each bootstraps .venv first):
#   make run    the graph on config/default.yaml
#   make test   the test suite
.PHONY: run test bootstrap bench colcon clean
CONFIG ?= config/default.yaml
PYTEST_ARGS ?=
# three workers (pytest-xdist) on two cores, each in a network namespace of its own:
# test/workers.py (two took 17 min on a quiet fresh clone: much of a test's time is waiting
# on the sim-paced graph, not computing)
# (pytest-rerunfailures, which colcon-core installs, is off: the suite reruns nothing, and its
# socket to the workers would not cross their namespaces)
PYTEST_WORKERS ?= -n 3 --dist loadgroup --no-loadscope-reorder -p no:rerunfailures

bootstrap:
	@bash tools/bootstrap.sh

run: bootstrap
	.venv/bin/python -m bellshadow_ros.cli launch $(CONFIG)

test: bootstrap
	.venv/bin/python -m pytest test $(PYTEST_WORKERS) $(PYTEST_ARGS)

bench: bootstrap
	@for b in bench/bench_*.py; do echo "== $$b"; .venv/bin/python $$b || exit 1; done

clean:
	rm -rf build install log .venv
