# make demo   run the main job          make test    run the test suite
# make bench  run every bench/bench_*.py  make clean   remove build output (distclean: also .venv)
#
# Every target creates or reuses the virtual environment .venv and installs into it what it needs:
# ROS 2 (Kilted) from the PyPI wheels, the Python dependencies and this package (editable).

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

# The command `make demo` runs: `antislip $(DEMO_ARGS)`.
DEMO_ARGS ?= run
PYTEST_ARGS ?=

ROS_WHEELS := "ros-rclpy>=9.1,<10" ros-std-msgs ros-sensor-msgs ros-rosgraph-msgs \
              ros-diagnostic-msgs ros-rmw-fastrtps-cpp ros-ament-index-python
PY_DEPS    := numpy pyyaml mcap mcap-ros2-support rosbags matplotlib pytest ruff \
              colcon-common-extensions colcon-ros python-can cantools \
              "dask[distributed]" pyarrow pandas polars tqdm cma numba scipy

# The upstream ROS 2 tools (launch, launch_ros, ros2cli) as wheels, when a folder of them is there
# (not on PyPI; a ROS 2 installation has them anyway): `make ROS_TOOL_WHEELS=DIR test`.
ROS_TOOL_WHEELS ?= $(wildcard ../shared/wheels)
ROS_TOOL_DEPS   := osrf-pycommon lark argcomplete psutil packaging importlib-metadata

# DDS traffic stays on this machine unless the caller says otherwise.
ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_AUTOMATIC_DISCOVERY_RANGE

.PHONY: demo test bench venv clean distclean

demo: $(STAMP)
	$(BIN)/antislip $(DEMO_ARGS)

test: $(STAMP)
	ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST $(BIN)/python -m pytest -q test $(PYTEST_ARGS)

bench: $(STAMP)
	@set -e; scripts="$(wildcard bench/bench_*.py)"; \
	if [ -z "$$scripts" ]; then echo "no bench/bench_*.py scripts"; fi; \
	for script in $$scripts; do echo "== $$script"; $(BIN)/python $$script; done

venv: $(STAMP)

$(BIN)/python:
	@$(PYTHON) -c 'import sys' 2>/dev/null || { \
	  echo "error: '$(PYTHON)' not found; install Python 3.10 to 3.13 or run: make PYTHON=/path/to/python3"; exit 1; }
	@$(PYTHON) -c 'import sys; sys.exit(not (3, 10) <= sys.version_info[:2] <= (3, 13))' || { \
	  echo "error: $(PYTHON) is Python $$($(PYTHON) -c 'import platform; print(platform.python_version())');" \
	       "the ROS 2 wheels need Python 3.10 to 3.13, e.g. make PYTHON=python3.12"; exit 1; }
	@echo "creating $(VENV) with $(PYTHON)"
	@$(PYTHON) -m venv $(VENV) || { rm -rf $(VENV); \
	  echo "error: '$(PYTHON) -m venv' failed (on Debian/Ubuntu: apt install python3-venv)"; exit 1; }

# Reinstall when the build description changes or a top-level Python package appears.
$(STAMP): $(BIN)/python setup.py setup.cfg package.xml Makefile $(wildcard */__init__.py)
	$(BIN)/python -m pip install $(ROS_WHEELS) $(PY_DEPS)
	$(BIN)/python -m pip install --no-deps --use-pep517 -e .
	@if [ -n "$(ROS_TOOL_WHEELS)" ]; then \
	  echo "installing the ROS 2 tools from $(ROS_TOOL_WHEELS)"; \
	  $(BIN)/python -m pip install --no-deps $(ROS_TOOL_WHEELS)/*.whl && \
	  $(BIN)/python -m pip install $(ROS_TOOL_DEPS); \
	else echo "no ROS 2 tool wheels (ROS_TOOL_WHEELS): the launch and ros2 tests will skip"; fi
	touch $@

clean:
	rm -rf build install log .pytest_cache .ruff_cache *.egg-info
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
