#!/usr/bin/env bash
# Runs every test of the project: formatting, lints, the API docs' links, the Rust workspace's
# unit, integration and doc tests, the Python package's tests, the C example, and the studio's
# end-to-end tests in headless Chromium.
# Needs: Rust (with clippy and rustfmt), Python 3.9+ with venv (maturin, numpy and pytest come
# from PyPI), Node.js with npm, and Debian's chromium
# (`.ci/run` installs what a fresh machine lacks).
set -euo pipefail
cd "$(dirname "$0")/.."

echo "== cargo fmt --check"
cargo fmt --all -- --check

echo "== cargo clippy"
cargo clippy --workspace --all-targets --quiet -- -D warnings

echo "== cargo doc (broken or private links in doc comments are errors)"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --quiet

echo "== cargo test"
# Property tests draw their cases from this seed, so a CI run is reproducible; set
# PROPTEST_RNG_SEED=random (or another number) to explore new cases.
if [ "${PROPTEST_RNG_SEED:-}" = random ]; then unset PROPTEST_RNG_SEED; else export PROPTEST_RNG_SEED="${PROPTEST_RNG_SEED:-20021}"; fi
cargo test --workspace --quiet

echo "== Python package: maturin wheel in a fresh virtual environment, pytest"
OCTEX_BIN="$(pwd)/target/debug/octex" bash crates/octex-py/tests/run.sh

echo "== C API: examples/c built with cc (shared and static), checked against octex sample"
OCTEX_BIN="$(pwd)/target/debug/octex" bash examples/c/run.sh

echo "== studio end-to-end tests (headless Chromium)"
bash web/e2e/run.sh
