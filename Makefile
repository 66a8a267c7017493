# Two commands for a new user: `make demo` and `make test`. Each installs what is missing, builds the
# package in Release into .catkin_ws/ at the package root, and runs.
SHELL := /bin/bash
WS ?= $(CURDIR)/.catkin_ws
export VSC_WS := $(WS)
export PATH := /usr/bin:/bin:$(PATH)

.PHONY: deps build test demo bench lint clean fixtures screenshot

deps:
	@scripts/install_deps.sh

build: deps
	@scripts/build.sh

test: build
	@scripts/run_tests.sh

demo: build
	@scripts/demo.sh

bench: build
	@$(WS)/devel/lib/virtual_sensor_calibration/bench

fixtures: build
	@scripts/make_fixtures.sh

screenshot: build
	@scripts/screenshot.sh

lint: deps
	@catkin_lint -W1 $(CURDIR) || true
	@catkin_lint -W0 --strict $(CURDIR)

clean:
	rm -rf $(WS)
