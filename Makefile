# distoxcal: `make demo` and `make test` set everything up on a fresh machine.

PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMPS := .stamps
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(VENV))/bin:$(PATH)

RUST_SOURCES := $(shell find crates -name '*.rs' -o -name Cargo.toml) Cargo.toml
DEMO_FILE := tests/data/real/distox2-a.csv

.PHONY: setup browser build demo test lint rust-test py-test bench clean wheel

# Debian's chromium, which only the workbench's browser tests drive through Playwright (no
# browser download: Playwright's own fetch cannot reach the internet here). `make demo` needs
# neither it nor root; `make test` installs it with apt where it can (as root), and otherwise
# stops at once with one line saying what to install. No test is skipped for want of it.
CHROMIUM ?= /usr/bin/chromium
export CHROMIUM

setup: $(STAMPS)/build

browser:
	@if [ -x "$(CHROMIUM)" ]; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium; \
	else \
		echo "make test needs Debian's chromium for the browser tests: install it (sudo apt-get install chromium) or set CHROMIUM=/path/to/chromium" >&2; \
		exit 1; \
	fi

$(STAMPS)/venv: pyproject.toml
	@mkdir -p $(STAMPS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q --group dev
	touch $@

$(STAMPS)/build: $(STAMPS)/venv $(RUST_SOURCES)
	$(VENV)/bin/maturin develop --release -q
	touch $@

build: $(STAMPS)/build

DEMO_NAME := demo-distox2-a

# The main job on bundled data: calibrate a file, then keep it in the default database (the
# user's data folder, or $$DISTOXCAL_DB), compute it there and show it.
demo: setup
	$(VENV)/bin/distoxcal calibrate $(DEMO_FILE) --groups four --no-shots
	-$(VENV)/bin/distoxcal calib delete $(DEMO_NAME) --instrument demo-X310 --yes >/dev/null 2>&1
	$(VENV)/bin/distoxcal instrument show demo-X310 >/dev/null 2>&1 || \
		$(VENV)/bin/distoxcal instrument add demo-X310 --family X310 --firmware 2.4
	$(VENV)/bin/distoxcal calib import $(DEMO_FILE) --name $(DEMO_NAME) --instrument demo-X310
	$(VENV)/bin/distoxcal calib compute $(DEMO_NAME) --instrument demo-X310 --algorithm auto --no-shots
	$(VENV)/bin/distoxcal calib show $(DEMO_NAME) --instrument demo-X310

# Cargo run by a parallel `make test` sees make's jobserver in MAKEFLAGS without its pipe, and
# warns; without MAKEFLAGS it uses every core as when run alone.
CARGO := MAKEFLAGS= cargo

lint: setup
	cargo fmt --all --check
	$(CARGO) clippy --all-targets -- -D warnings
	$(VENV)/bin/ruff check python tests
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest distoxcal._core --allowlist stubtest-allowlist.txt

rust-test:
	$(CARGO) test -p distoxcal-core

# On three workers for two cores: most of the suite waits (on the browser, the served workbench,
# the simulated instrument's links) rather than computes, so a third process fills the waits. On
# 2026-12-24 (1,670 tests) a fresh clone's make test took 10 min 7 s on two workers (pytest 8 min
# 4 s beside the lint and the Rust tests), and pytest alone 4 min 46 s on three.
PYTEST_WORKERS ?= 3

# The 20 slowest tests are listed at the end, to watch the 10-minute budget.

py-test: setup browser
	$(PY) -m pytest -q -n $(PYTEST_WORKERS) --durations=20 tests python/distoxcal

# The lint, the Rust tests and the Python tests side by side: pytest mostly waits, and the
# compilers use the cores meanwhile (from a fresh clone the lint took 58 s and the Rust tests
# 78 s, one after the other, before pytest began). Any of them failing fails the target. Their
# output is not held back to be printed whole (make -O): pytest's progress shows as it runs.
test: setup browser
	$(MAKE) --no-print-directory -j3 lint rust-test py-test

bench: setup
	cargo bench -p distoxcal-core --bench heeb
	$(PY) benches/python_api.py
	$(PY) benches/api_vs_engine.py
	$(PY) benches/accuracy.py --seeds 100
	$(PY) benches/verdict.py --seeds 100
	$(PY) benches/readers.py
	$(PY) benches/sizes.py
	$(PY) benches/startup.py
	$(PY) benches/survey_check.py
	$(PY) benches/guided.py --sessions 100 --times
	$(PY) benches/guided.py --leverage 100
	$(PY) benches/instrument_check.py
	$(PY) benches/web_responsive.py

# An abi3 wheel for someone who only wants the tool: it installs with pip or pipx and runs
# without Rust.
wheel: $(STAMPS)/venv
	$(VENV)/bin/maturin build --release --out dist

clean:
	rm -rf $(STAMPS) target
