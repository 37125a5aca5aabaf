# One place for the developer and CI commands. `make demo` and `make test` are the README's
# quick start; `.ci/run` calls `make ci`.
VENV ?= .venv
PY := $(VENV)/bin/python
EXTRAS ?= dev,train
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(VENV))/bin:$(PATH)

.PHONY: setup setup-demo demo test test-rust test-python lint bench ci wheel-check fuzz

$(PY):
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip "maturin>=1.9,<2"

# Release build of the extension plus the Python dependencies (and the extras tests need).
setup: $(PY)
	$(VENV)/bin/maturin develop --release --quiet --extras $(EXTRAS)

# The demo needs only the base install: onnxruntime inference, no torch (no extras).
setup-demo: $(PY)
	$(VENV)/bin/maturin develop --release --quiet

demo: setup-demo
	$(VENV)/bin/srvo demo

test-rust:
	cargo test --workspace --exclude srvo-py
	cargo test --benches --workspace --exclude srvo-py

test-python: setup
	$(PY) -m pytest

test: test-rust test-python

lint: setup
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets -- -D warnings
	$(VENV)/bin/ruff check --no-cache python tests bench fuzz/python
	$(VENV)/bin/ruff format --check --no-cache python tests bench fuzz/python
	$(VENV)/bin/mypy
	$(PY) -m mypy.stubtest srvo._srvo --allowlist .stubtest-allowlist

bench: setup
	cargo bench -p srvo-synth
	$(PY) bench/bench_data.py

ci: lint test

# The installed wheel, away from the source tree (also the last step of .ci/run).
wheel-check: setup
	.ci/wheel-check

# Coverage-guided fuzzing by hand (nightly + cargo-fuzz); see fuzz/README.md.
FUZZ_SECS ?= 600
fuzz:
	cd fuzz && nice -n 10 cargo +nightly fuzz run camera_rectify -- -max_total_time=$(FUZZ_SECS)
	cd fuzz && nice -n 10 cargo +nightly fuzz run synth_scene -- -max_total_time=$(FUZZ_SECS)
	nice -n 10 $(PY) fuzz/python/fuzz_parsers.py --minutes $$(( $(FUZZ_SECS) / 60 ))
