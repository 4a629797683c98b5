#!/usr/bin/env bash
# Builds the octex Python package with maturin (from PyPI) into a fresh virtual environment,
# installs the wheel, and runs the pytest suite against it and the `octex` command.
#
# The wheel is built in cargo's dev profile: it shares target/debug with the workspace's
# builds (dependencies at opt-level 2, as [profile.dev.package."*"] says), so only the
# workspace crates compile again, unoptimized; a release build would recompile everything
# (minutes on 2 cores). Users' `pip install ./crates/octex-py` builds in release.
#
# OCTEX_BIN: the `octex` binary to compare with (default: built here, target/debug/octex).
set -euo pipefail
cd "$(dirname "$0")/../../.."
root=$(pwd)
venv="$root/target/py-test-venv"
wheels="$root/target/py-test-wheels"
rm -rf "$venv" "$wheels"
python3 -m venv "$venv"
"$venv/bin/pip" install -q --disable-pip-version-check "maturin>=1.7,<2" "numpy>=1.21" "pytest>=7"
"$venv/bin/maturin" build --quiet -m crates/octex-py/Cargo.toml --profile dev -o "$wheels"
"$venv/bin/pip" install -q --disable-pip-version-check --no-deps "$wheels"/octex-*.whl
if [ -z "${OCTEX_BIN:-}" ]; then
  cargo build --quiet -p octex-cli
  export OCTEX_BIN="$root/target/debug/octex"
fi
export OCTEX_MODELS="$root/../shared/models"
# From the tests folder, so that `import octex` finds the installed wheel, not the sources.
cd crates/octex-py/tests
exec "$venv/bin/python" -m pytest -q -p no:cacheprovider "$@"
