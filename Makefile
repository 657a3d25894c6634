# semloc: set-up, tests and the demo. Every target installs what it needs,
# idempotently, on a fresh Debian 12 machine (root, or sudo for apt).
SHELL := /bin/bash
.DEFAULT_GOAL := help

VENV      := .venv
PY        := $(VENV)/bin/python
WS        := .ws
SUDO      := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
APT_PKGS  := ros-core-dev catkin ros-message-generation ros-std-msgs ros-std-srvs \
             ros-sensor-msgs ros-geometry-msgs ros-nav-msgs \
             python3-rospy python3-roslaunch python3-rostopic python3-rosmsg python3-rosservice \
             python3-rosnode python3-rosgraph python3-std-msgs python3-std-srvs python3-rosbag python3-roslz4 \
             python3-sensor-msgs python3-geometry-msgs python3-nav-msgs python3-catkin-pkg \
             python3-venv python3-dev build-essential cmake \
             libopenni2-0 libopenni2-dev chromium \
             python3-tf2-ros ros-tf2-msgs python3-tf2-msgs python3-visualization-msgs ros-visualization-msgs \
             python3-diagnostic-updater python3-diagnostic-msgs ros-diagnostic-msgs \
             python3-dynamic-reconfigure libdynamic-reconfigure-config-init-mutex-dev \
             rviz xvfb xauth imagemagick
# The environment every command runs in: Debian's ROS hooks, the catkin devel
# space (generated messages) and the venv.
RUN       := source $(CURDIR)/scripts/semloc_env.sh &&
PYTEST_ARGS ?=
DEMO_ARGS ?=

.PHONY: help setup apt venv catkin test demo bench evaluate evaluate-mapping clean
help:
	@echo "make demo   - set up (apt, venv, pip, catkin) and run the paper's experiment"
	@echo "make test   - set up and run the whole test suite"
	@echo "make bench  - set up and run the benchmarks (figures, not pass/fail)"
	@echo "make evaluate - held-out accuracy figures: seeds 1-10 of uc3m and building (out/evaluate/summary.md, ~6 min)"
	@echo "make evaluate-mapping - build maps of held-out simulated tours and score them (docs/mapping.md)"
	@echo "make clean  - remove the venv, the catkin workspace and generated files"

setup: apt venv catkin

# apt: only when a package is missing (dpkg-query), so a second run is quick.
apt:
	@missing=$$(for p in $(APT_PKGS); do dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q "install ok installed" || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  echo "apt: installing $$missing"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq $$missing; \
	else echo "apt: all packages present"; fi

venv: $(VENV)/.stamp
$(VENV)/.stamp: setup.py
	@[ -x $(PY) ] || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install -q -U pip setuptools wheel
	$(PY) -m pip install -q -e '.[test]'
	@touch $@

# catkin: the repository is the package; the workspace links to it.
catkin: $(WS)/.stamp
$(WS)/.stamp: package.xml CMakeLists.txt setup.py $(wildcard msg/*.msg srv/*.srv nodes/* cfg/*.cfg) src/semloc/core/params.py src/semloc/pipeline/segment.py
	@mkdir -p $(WS)/src && ln -sfn ../.. $(WS)/src/semloc
	source /etc/catkin/profile.d/1.ros_distro.sh 2>/dev/null; \
	catkin_make -C $(WS) --force-cmake -DPYTHON_EXECUTABLE=/usr/bin/python3 -DCATKIN_ENABLE_TESTING=OFF > $(WS)/catkin_make.log 2>&1 \
	  || { tail -40 $(WS)/catkin_make.log; exit 1; }
	@echo "catkin: built ($(WS)/devel)"
	@touch $@

# pytest exits 5 when it collects no test: that is a failure for us too, but
# with a message that says so rather than a bare code.
test: setup
	@$(RUN) cd $(CURDIR) && $(PY) -m pytest $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc = 5 ]; then echo "make test: pytest collected no tests"; fi; exit $$rc

demo: setup
	@$(RUN) cd $(CURDIR) && $(VENV)/bin/semloc demo $(DEMO_ARGS)

bench: setup
	@$(RUN) cd $(CURDIR) && for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

evaluate: setup
	@$(RUN) cd $(CURDIR) && scripts/evaluate.sh

# The map-building figures of docs/mapping.md (held-out seeds 300-319; EVAL_MAPPING_ARGS to narrow).
EVAL_MAPPING_ARGS ?=
evaluate-mapping: setup
	@$(RUN) cd $(CURDIR) && semloc map evaluate --out-dir eval-mapping $(EVAL_MAPPING_ARGS)

clean:
	rm -rf $(VENV) $(WS) demo-report .pytest_cache
