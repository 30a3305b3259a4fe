#!/usr/bin/env bash
# The README's test command: set up from nothing (or check the set-up is current),
# then run the whole test suite, lint included.  Extra arguments go to pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
# shellcheck disable=SC1091
source ./env.sh
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# A domain of its own for this run, so parallel runs on one machine do not meet.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}"
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
exec python -m pytest "$@"
