#!/usr/bin/env bash
# The README's test command: set up from nothing (or check the set-up is current),
# then run the whole test suite, lint included.  Extra arguments go to pytest.
#   --quick (first): the quick loop for developers, the tests marked neither `graph` (ROS 2
#   nodes over DDS) nor `slow` (long studies), in under 2 minutes; CI runs everything.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
quick=false
if [ "${1:-}" = --quick ]; then
  quick=true
  shift
fi
bash scripts/setup.sh
# shellcheck disable=SC1091
source ./env.sh
if [ "$quick" = true ]; then
  export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST  # in case a test starts ROS all the same
  # The upstream tools where an earlier full run installed them (the launch files' tests use
  # launch_ros without starting ROS); the quick loop installs nothing.
  if [ -f "$VIRTUAL_ENV/opt/ros2-tools/setup.sh" ]; then
    # shellcheck disable=SC1091
    source "$VIRTUAL_ENV/opt/ros2-tools/setup.sh"
  fi
  exec python -m pytest -m 'not graph and not slow' "$@"
fi
# The firmware's tools (a C compiler, the ARM cross compiler, QEMU): apt-get installs what is
# missing, as root; under CI=true a tool still missing fails the run, naming it.
bash scripts/firmware_tools.sh
# Aravis, its simulated GigE Vision camera and PyGObject in the venv, for the GenICam camera
# source: installed when missing (apt as root, pip); under CI=true still missing fails the run.
bash scripts/aravis_tools.sh "$VIRTUAL_ENV"
# The upstream ros2 CLI and launch, where the machine has them (`../shared/ros2-tools`; a
# user's fresh machine has not): into the venv, never into the project.  Without them the
# tests that use them skip, saying how to get them; under CI=true their absence fails the run.
tools="${RISLEY_ROS2_TOOLS:-$root/../shared/ros2-tools}"
no_tools() {
  if [ "${CI:-}" = true ]; then
    echo "[test] $1: CI=true requires the upstream ros2 CLI and launch; failing the run" >&2
    exit 1
  fi
  echo "[test] $1: the tests through the ros2 CLI skip"
}
if [ -f "$tools/install.sh" ]; then
  if bash "$tools/install.sh"; then
    # shellcheck disable=SC1091
    source "$VIRTUAL_ENV/opt/ros2-tools/setup.sh"
  else
    no_tools "$tools/install.sh failed (its output is above)"
  fi
else
  no_tools "no $tools/install.sh"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# A domain of its own for this run, so parallel runs on one machine do not meet.
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}"
echo "[test] ROS_DOMAIN_ID=$ROS_DOMAIN_ID ROS_AUTOMATIC_DISCOVERY_RANGE=$ROS_AUTOMATIC_DISCOVERY_RANGE"
exec python -m pytest "$@"
