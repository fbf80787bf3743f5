#!/usr/bin/env bash
# End-to-end comparison: the isam CLI on the bundled datasets (incremental and batch, median of 5,
# peak RSS), against iSAM 1.7 (constants) and GTSAM 4.3 / g2o (run here). See bench/README.md.
#   bench/compare.sh [--quick] [--reps N] [--no-gtsam] [--no-g2o] [--gtsam-datasets a,b] [--datasets a,b] [--isam17 BIN]
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x /usr/bin/time ]; then
    echo "installing GNU time (/usr/bin/time) for peak RSS" >&2
    if [ "$(id -u)" = 0 ]; then apt-get install -y time >&2 || { apt-get update >&2 && apt-get install -y time >&2; }
    else echo "/usr/bin/time missing: apt-get install -y time" >&2; exit 1; fi
fi
exec python3 bench/compare.py "$@"
