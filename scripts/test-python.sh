#!/usr/bin/env bash
# Build and install the Python package into a fresh virtual environment, then run its test suite
# (which also runs the Python examples). Needs only Rust (cargo) and Python >= 3.9 with venv/pip.
#
#   scripts/test-python.sh            # venv in .venv-python (recreated)
#   VENV=/tmp/v scripts/test-python.sh
#   PYTHON=python3.11 scripts/test-python.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3}"
VENV="${VENV:-.venv-python}"
rm -rf "$VENV"
"$PYTHON" -m venv "$VENV"
"$VENV/bin/python" -m pip install --quiet --upgrade pip
# builds the extension with maturin (the build backend named in bindings/python/pyproject.toml)
"$VENV/bin/python" -m pip install "./bindings/python[test]"
# the CLI comparison in tests/test_dataset.py uses target/release/isam when it exists
"$VENV/bin/python" -m pytest -q bindings/python/tests "$@"
