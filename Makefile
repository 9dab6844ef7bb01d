# MiniCity FailureNet stack. The two commands a newcomer needs: `make demo` and `make test`.
SHELL := /bin/bash
ROOT := $(CURDIR)
ENV := source $(ROOT)/env.sh
PYTEST_ARGS ?=

.PHONY: setup setup-car demo test test-unit test-integration test-car bench lint table2 ship-models detection-benchmark ship-benchmark-models clean

setup:  ## install ROS 1, the venv and build the catkin workspace (idempotent); MINICITY_PROFILE=car: as setup-car
	@bash scripts/setup.sh

# On a car computer (Debian 12, or Ubuntu 20.04 with Noetic's Python 3.8): the venv gets only what the car's
# nodes import (requirements-car.txt), no torch or training stack. MINICITY_SYSTEM_OPENCV=1: the system's OpenCV,
# built with GStreamer, instead of the pip wheel (a CSI camera); MINICITY_CAR_TOOLS=1: calibration tool, chrony.
setup-car:  ## the car computer's install: ROS 1, a venv of the car profile, the catkin workspace
	@MINICITY_PROFILE=car bash scripts/setup.sh

demo: setup  ## the main job in SIL: city, cars, intersection manager, live status, report
	@$(ENV) && python scripts/demo.py

# Two pytest workers (pytest-xdist), each module whole on one worker (tests/conftest.py's scheduler).
# The closed-loop sessions with cameras at x1 and the hardware drivers' real-time deadlines (modules
# marked xdist_group("live_sil")) run one after another on one worker while the other runs the lighter tests: two of them at once would share
# this 2-core machine's CPU and fall behind real time.
XDIST := -n 2

test: setup lint  ## the whole suite: the car tests (scripts/run_car_tests.sh), then the integration tests (real ROS masters), with the unit tests (no ROS) beside both at idle CPU priority
	@$(ENV) && bash scripts/run_tests.sh $(XDIST) $(PYTEST_ARGS)

test-unit: setup
	@$(ENV) && python -m pytest -q -p no:cacheprovider tests/unit $(PYTEST_ARGS)

test-integration: setup
	@$(ENV) && python -m pytest -q -p no:cacheprovider tests/integration $(PYTEST_ARGS)

test-car: setup  ## the car tests (part of make test): under Python 3.8 as on Noetic, and with the system's OpenCV
	@$(ENV) && bash scripts/run_car_tests.sh $(PYTEST_ARGS)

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
