# Two commands on a fresh machine (each bootstraps .venv first):
#   make run    the graph on config/default.yaml
#   make test   the test suite
.PHONY: run test bootstrap bench colcon clean
CONFIG ?= config/default.yaml
PYTEST_ARGS ?=
# two workers (pytest-xdist), each in a network namespace of its own: test/workers.py
# (three were faster, 11 min 50 s, but a quiet fresh clone then failed three load races)
# (pytest-rerunfailures, which colcon-core installs, is off: the suite reruns nothing, and its
# socket to the workers would not cross their namespaces)
PYTEST_WORKERS ?= -n 2 --dist loadgroup --no-loadscope-reorder -p no:rerunfailures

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
