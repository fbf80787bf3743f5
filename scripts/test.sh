#!/usr/bin/env bash
# The whole test suite: the Rust workspace (core, CLI) and, when the Python bindings are present,
# the Python package built into a fresh virtual environment and its pytest suite.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo test --release --workspace --exclude isam-python 2>/dev/null || cargo test --release
if [ -x scripts/test-python.sh ]; then
  scripts/test-python.sh
fi
