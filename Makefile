# The front door. `make help` lists the targets.
PY ?= python3
export PIP_DISABLE_PIP_VERSION_CHECK = 1

# MCA_LEAN_DISK=1 (.ci/run sets it): a fresh machine's disk may be small, so no caches are
# kept (pip's, cargo's incremental one) and each Rust build's output goes once its step is
# done (release after install, clippy's after lint, the tests' after test-rust): the
# extension is installed in python/mca_server by then, and pytest needs no target.
ifeq ($(MCA_LEAN_DISK),1)
export CARGO_INCREMENTAL = 0
export PIP_NO_CACHE_DIR = 1
DROP_RELEASE = cargo clean --release --quiet
DROP_DEBUG = cargo clean --profile dev --quiet
else
DROP_RELEASE = @true
DROP_DEBUG = @true
endif

.PHONY: help install deps demo test lint test-rust test-py test-fast test-timing fuzz bench

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

install:  ## build the Rust core (release) and install mca with its test tools
	$(PY) -m pip install --quiet -e ".[test]"
	$(DROP_RELEASE)

deps:  ## what the tests need beyond pip and cargo (clippy, rustfmt, headless chromium)
	bash tools/setup_test_deps.sh

demo: install  ## the main job: a simulated drive cued over Zenoh, logged to MCAP (out/demo)
	mca demo --out out/demo

lint:  ## rustfmt, clippy, ruff, mypy, stubtest
	cargo fmt --all --check
	cargo clippy --workspace --all-targets --locked -- -D warnings
	$(PY) -m ruff check python tests tools
	$(PY) -m ruff format --check python tests tools
	$(PY) -m mypy
	$(PY) -m mypy.stubtest mca_server._core
	$(DROP_DEBUG)

test-rust:  ## the Rust core's tests (no Python needed)
	cargo test -p mca_core -p mca_link --locked
	$(DROP_DEBUG)

test-py:  ## the Python test suite (real Clarabel, real Zenoh, real MCAP)
	$(PY) -m pytest -q

test-fast:  ## the Python suite without the slow tests (quick feedback while working)
	$(PY) -m pytest -q -m "not slow and not timing"

test-timing:  ## tests with tight wall-clock thresholds: run alone, on a quiet machine
	cargo test -p mca_core --locked -- --ignored
	$(PY) -m pytest -q -m timing

FUZZ_TESTS = wire csv config table log

fuzz:  ## long seeded fuzzing: 20 000 examples per fuzz test, 100 000 per decoder/loader (~50 min)
	PROPTEST_CASES=100000 cargo test -p mca_core --locked --release --test fuzz_table
	for t in $(FUZZ_TESTS); do \
		HYPOTHESIS_PROFILE=fuzz $(PY) -m pytest -q -p no:cacheprovider \
			--hypothesis-show-statistics --durations=0 tests/test_fuzz_$$t.py || exit 1; \
	done

test: install deps lint test-rust test-py  ## the whole test suite, set-up included (what CI runs)

bench:  ## benchmarks: criterion, build vs PPOPT, cueing throughput
	cargo bench -p mca_core
	$(PY) tools/bench_build.py
	$(PY) tools/bench_core.py
	$(PY) tools/bench_hexapod.py --skip-criterion
