# The two entry points of the README: `make run` and `make test`.
# Both set up (or reuse) the venv first; see scripts/setup_env.sh.

VENV ?= $(CURDIR)/.venv
PYTHON := $(VENV)/bin/python
export AASTAR_VENV := $(VENV)

# DDS discovery stays on this machine; ROS logs stay in the run's folder.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
RUN_DIR ?= $(CURDIR)/runs
TEST_DIR ?= $(CURDIR)/build/test
# A domain of its own per test run, so parallel runs on one machine never hear
# each other (override: make test ROS_DOMAIN_ID=N, 0..101).
TEST_DOMAIN_ID ?= $(shell echo $$(( $$$$ % 90 + 10 )))
PYTEST_ARGS ?=

.PHONY: setup run test lock clean

setup:
	bash scripts/setup_env.sh

# The main job: the planner node answers a task set with learning on; the learned matrix stays in
# $(RUN_DIR)/ros_home/aastar_ros/, and the next run continues from it.
run: setup
	mkdir -p $(RUN_DIR)/ros_log $(RUN_DIR)/ros_home
	ROS_LOG_DIR=$(RUN_DIR)/ros_log ROS_HOME=$(RUN_DIR)/ros_home $(VENV)/bin/aastar demo

test: setup
	rm -rf $(TEST_DIR)
	mkdir -p $(TEST_DIR)/ros_log $(TEST_DIR)/ros_home
	ROS_LOG_DIR=$(TEST_DIR)/ros_log ROS_HOME=$(TEST_DIR)/ros_home \
	ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$(TEST_DOMAIN_ID)} \
	$(PYTHON) -m pytest $(PYTEST_ARGS)

# Record the exact version of every installed package (run in a fresh clone).
lock: setup
	{ echo "# Exact versions of all packages installed from requirements.txt + build-requirements.txt."; \
	  echo "# Used as pip constraints by scripts/setup_env.sh. Regenerate in a fresh clone: make lock"; \
	  $(PYTHON) -m pip freeze --exclude-editable --exclude aastar-interfaces --exclude aastar-ros; \
	} > requirements.lock.new
	mv requirements.lock.new requirements.lock

clean:
	rm -rf build runs
