#!/usr/bin/env bash
# Set up (if needed) and run the whole test suite on one stack. This is the command .ci/run calls,
# once per supported stack:
#   bash scripts/run_tests.sh [pytest args]                              (latest, .venv)
#   MANIP_KINEMATICS_STACK=noble bash scripts/run_tests.sh [pytest args]  (noble, .venv-noble)
# DDS traffic is isolated per run: a random ROS_DOMAIN_ID and localhost-only discovery.
# MANIP_KINEMATICS_SKIP_SETUP=1 runs on the environment MANIP_KINEMATICS_VENV names as it is (one
# you keep yourself: setup.sh refuses a venv it did not make).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
stack="${MANIP_KINEMATICS_STACK:-latest}"
case "$stack" in
  latest) default_venv="$root/.venv" ;;
  noble) default_venv="$root/.venv-noble" ;;
  *) echo "run_tests.sh: unknown stack '$stack' (choose latest or noble)" >&2; exit 2 ;;
esac
venv="${MANIP_KINEMATICS_VENV:-$default_venv}"
if [ "${MANIP_KINEMATICS_SKIP_SETUP:-0}" != 1 ]; then
  MANIP_KINEMATICS_VENV="$venv" bash "$root/scripts/setup.sh" "$stack"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 90) + 10 ))}"
cd "$root"
probe='import platform, numpy; print(platform.python_version(), numpy.__version__)'
versions="$("$venv/bin/python" -c "$probe")"
echo "== stack $stack: Python ${versions% *}, numpy ${versions#* }"
exec "$venv/bin/python" -m pytest "$@"
