# Two commands for a new user: `make demo` and `make test`. Each installs what is missing, builds the
# package in Release into .catkin_ws/ at the package root, and runs.
# `make deps` leaves all that the README's commands use: the system packages and the built workspace, so that
# `source .catkin_ws/devel/setup.bash && rosrun virtual_sensor_calibration calibrate --help` works after it.
SHELL := /bin/bash
WS ?= $(CURDIR)/.catkin_ws
export VSC_WS := $(WS)
export PATH := /usr/bin:/bin:$(PATH)

.PHONY: system-deps deps build test demo bench lint clean fixtures screenshot check-ubuntu2004 sanitize

system-deps:
	@scripts/install_deps.sh

build: system-deps
	@scripts/build.sh

deps: build

test: build
	@scripts/run_tests.sh

demo: build
	@scripts/demo.sh

# make bench: the bench's JSON into $(BENCH_DIR)/bench.json, its charts into $(BENCH_CHARTS) (both in the
# git-ignored workspace by default). Arguments of bench through BENCH_ARGS, e.g.
#   make bench BENCH_ARGS="--trials 10 --groups 3" BENCH_CHARTS=docs/images
BENCH_DIR ?= $(WS)/bench
BENCH_CHARTS ?= $(BENCH_DIR)
BENCH_ARGS ?=
bench: build
	@mkdir -p $(BENCH_DIR)
	$(WS)/devel/lib/virtual_sensor_calibration/bench --json $(BENCH_ARGS) > $(BENCH_DIR)/bench.json
	/usr/bin/python3 scripts/plot_bench.py $(BENCH_DIR)/bench.json --out $(BENCH_CHARTS)

fixtures: build
	@scripts/make_fixtures.sh

screenshot: build
	@scripts/screenshot.sh

lint: system-deps
	@catkin_lint -W1 $(CURDIR) || true
	@catkin_lint -W0 --strict $(CURDIR)

# Build and test in an Ubuntu 20.04 root (debootstrap; root and a Debian host): the libraries ROS Noetic builds against.
check-ubuntu2004:
	@scripts/check_ubuntu2004.sh

# The gtests built with AddressSanitizer and UndefinedBehaviorSanitizer, in $(WS)/sanitize (about 30 min the first time).
sanitize: system-deps
	@scripts/sanitize.sh

clean:
	rm -rf $(WS)
