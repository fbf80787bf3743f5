#!/usr/bin/env bash
# Print the module import graph of crates/isam/src (module [layer] -> modules it imports) and check
# it: no cycle, every import points to a strictly lower layer, every top-level module placed in the
# layer table of crates/isam/tests/architecture.rs. Exits non-zero on a violation, listing them all.
#
#   scripts/module-graph.sh
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo test --release -p isam --test architecture -- --nocapture --test-threads=1 "$@"
