#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite. This is the command .ci/run calls.
# DDS traffic is isolated per run: a random ROS_DOMAIN_ID and localhost-only discovery.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$root/scripts/setup.sh"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 90) + 10 ))}"
cd "$root"
exec "$root/.venv/bin/python" -m pytest "$@"
