# MiniCity FailureNet stack. The two commands a newcomer needs: `make demo` and `make test`.
SHELL := /bin/bash
ROOT := $(CURDIR)
ENV := source $(ROOT)/env.sh
PYTEST_ARGS ?=

.PHONY: setup demo test test-unit test-integration bench lint table2 ship-models detection-benchmark ship-benchmark-models clean

setup:  ## install ROS 1, the venv and build the catkin workspace (idempotent)
	@bash scripts/setup.sh

demo: setup  ## the main job in SIL: city, cars, intersection manager, live status, report
	@$(ENV) && python scripts/demo.py

# Two pytest workers (pytest-xdist), each module whole on one worker (tests/conftest.py's scheduler).
# The closed-loop sessions with cameras at x1 and the hardware drivers' real-time deadlines (modules
# marked xdist_group("live_sil")) run one after another on one worker while the other runs the lighter tests: two of them at once would share
# this 2-core machine's CPU and fall behind real time.
XDIST := -n 2

test: setup lint  ## the whole suite: integration tests (real ROS masters) with the unit tests (no ROS) beside them at idle CPU priority
	@$(ENV) && bash scripts/run_tests.sh $(XDIST) $(PYTEST_ARGS)

test-unit: setup
	@$(ENV) && python -m pytest -q -p no:cacheprovider tests/unit $(PYTEST_ARGS)

test-integration: setup
	@$(ENV) && python -m pytest -q -p no:cacheprovider tests/integration $(PYTEST_ARGS)

lint: setup  ## catkin_lint -W2 of the workspace: errors fail
	@$(ENV) && PATH=/usr/bin:$$PATH catkin_lint -W2 --quiet --strict --ignore description_boilerplate src

bench: setup  ## run bench/bench_*.py and write bench/RESULTS.md (training on data/table2/dataset when present)
	@$(ENV) && if [ -d data/table2/dataset ]; then export MINICITY_BENCH_DATA=data/table2/dataset; fi && \
	  python bench/run_all.py --out bench/RESULTS.md

table2: setup  ## regenerate data, train every network, write the validation table (data/table2/)
	@$(ENV) && scripts/table2.sh data/table2

ship-models: setup  ## as table2, then copy its figure-eight models (models/figure8/) and the table into the repository
	@$(ENV) && SHIP=1 scripts/table2.sh data/table2

detection-benchmark: setup  ## issue 16: city-traffic data, every network and baseline, the benchmark table (data/benchmark/)
	@$(ENV) && scripts/benchmark.sh data/benchmark

ship-benchmark-models: setup  ## as detection-benchmark, then ship its models (intersection_manager/models/) and tables (results/benchmark/)
	@$(ENV) && SHIP=1 scripts/benchmark.sh data/benchmark

clean:
	rm -rf catkin_ws/build catkin_ws/devel .setup-stamp
