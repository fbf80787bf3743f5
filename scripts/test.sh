#!/usr/bin/env bash
# The whole test suite: the Rust workspace (core library and CLI: unit, integration and doc tests),
# then the Python package built into a fresh virtual environment and its pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --release --workspace --exclude isam-python
scripts/test-python.sh
