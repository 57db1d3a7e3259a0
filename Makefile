# deepc_avoidance: everything a fresh machine needs comes from here.
#   make build   .venv/ (pinned: requirements.txt + constraints.txt) and colcon build
#   make test    build, ros2 tools (../shared/ros2-tools, if present), colcon test,
#                colcon test-result (non-zero exit on any failure)
#   make demo    build, closed-loop demo (guidance_node + sim_vehicle over DDS) -> out/demo/
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
STAMP := $(VENV)/.installed
ACTIVATE := source $(VENV)/bin/activate
# The Jazzy `ros2` CLI, launch and launch_testing for the tests (CI has this folder; without it
# the tests that need them are skipped, saying why).
ROS2_TOOLS := ../shared/ros2-tools/install.sh
TOOLS_STAMP := $(VENV)/.ros2-tools
# A venv-only ROS set-up leaves AMENT_PREFIX_PATH empty after sourcing install/setup.bash.
ROS_ENV := $(ACTIVATE) && source install/setup.bash && \
	export AMENT_PREFIX_PATH=$(CURDIR)/install/deepc_avoidance:$${AMENT_PREFIX_PATH:-}
BIN := install/deepc_avoidance/lib/deepc_avoidance
SCENARIO ?= config/scenarios/paper_course.yaml

.PHONY: all venv build tools test demo bags results benchmark clean

all: build

$(STAMP): requirements.txt constraints.txt
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r requirements.txt -c constraints.txt
	touch $(STAMP)

venv: $(STAMP)

$(TOOLS_STAMP): $(STAMP) $(wildcard $(ROS2_TOOLS) $(dir $(ROS2_TOOLS))wheels/*.whl)
	bash $(ROS2_TOOLS) $(VENV) 2>&1 | grep -v '^WARNING: Location' ; test $${PIPESTATUS[0]} -eq 0
	touch $(TOOLS_STAMP)

tools: $(if $(wildcard $(ROS2_TOOLS)),$(TOOLS_STAMP))

build: $(STAMP)
	$(ACTIVATE) && colcon build --event-handlers console_cohesion+ 2>&1 | tail -n 5

test: build tools
	rm -rf build/deepc_avoidance/pytest_cache log/latest_test
	$(ROS_ENV) && colcon test --event-handlers console_direct+ \
		--pytest-args -p no:cacheprovider -q -rfEs --durations=30 ; \
	$(ACTIVATE) && colcon test-result --verbose

demo: build
	rm -rf out/demo
	$(ROS_ENV) && $(BIN)/closed_loop --scenario $(SCENARIO) \
		--record out/demo/bag --summary out/demo/summary.json

bags: build
	$(ROS_ENV) && bash bags/record.sh

benchmark: build
	$(ROS_ENV) && $(BIN)/benchmark --json out/benchmark/rows.json --plot out/benchmark/paper.png

results: build
	$(ROS_ENV) && bash docs/make_results.sh

clean:
	rm -rf build install log out
