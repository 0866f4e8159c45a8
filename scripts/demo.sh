#!/usr/bin/env bash
# Set up (if needed) and run the main job on the embedded default: the node on the bundled
# angular_3dof arm, fed by the demo publisher, with its live output printed once a second.
# Then record the node's outputs for a few seconds into a rosbag2 (MCAP) and render the
# peak-load report and plots from that recording into out/demo/.
#   DEMO_SECONDS=10 DESCRIPTION=angular_3dof bash scripts/demo.sh
# The environment is setup.sh's venv (MANIP_KINEMATICS_VENV, MANIP_KINEMATICS_STACK choose it).
# MANIP_KINEMATICS_SKIP_SETUP=1 runs the executables of the environment MANIP_KINEMATICS_VENV
# names as it is, without setup.sh: for an environment you keep yourself (setup.sh refuses one it
# did not make).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ "${MANIP_KINEMATICS_SKIP_SETUP:-0}" != 1 ]; then
  bash "$root/scripts/setup.sh"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( (RANDOM % 90) + 10 ))}"
seconds="${DEMO_SECONDS:-10}"
description="${DESCRIPTION:-angular_3dof}"
record_seconds="${RECORD_SECONDS:-6}"
out="${DEMO_OUT:-$root/out/demo}"
venv=".venv"; [ "${MANIP_KINEMATICS_STACK:-latest}" = noble ] && venv=".venv-noble"  # setup.sh's
bin="${MANIP_KINEMATICS_VENV:-$root/$venv}/lib/manip_kinematics"
for executable in kinematics_node joint_state_demo record_outputs; do
  if [ ! -x "$bin/$executable" ]; then
    echo "demo.sh: $bin/$executable is missing: the environment has no manip_kinematics" \
         "installed (run bash scripts/setup.sh, or install the package into it)" >&2
    exit 2
  fi
done

# Only a folder this script made (it holds the marker file) is replaced; anything else is kept.
marker="$out/.manip_kinematics-demo"
if [ -e "$out" ] && [ ! -f "$marker" ]; then
  echo "demo.sh: $out exists and was not written by the demo: not touching it" \
       "(set DEMO_OUT to a new folder, or remove it yourself)" >&2
  exit 2
fi
[ -f "$marker" ] && rm -rf -- "$out"
mkdir -p "$out"
touch "$marker"

pids=()
cleanup() { for pid in "${pids[@]}"; do kill -INT "$pid" 2>/dev/null || true; done; wait 2>/dev/null || true; }
trap cleanup EXIT

echo "== node on '$description' fed by joint_state_demo for ${seconds}s (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"
"$bin/kinematics_node" --ros-args -p "description:=$description" -p echo_period:=1.0 &
pids+=($!)
"$bin/joint_state_demo" --ros-args -p "description:=$description" -p rate_hz:=100.0 &
pids+=($!)

sleep 2
echo "== recording the node's outputs for ${record_seconds}s into $out/recording, then the report from it"
"$bin/record_outputs" --description "$description" --duration "$record_seconds" \
  -o "$out/recording" --report "$out/report"
remaining=$(( seconds - 2 - record_seconds ))
if [ "$remaining" -gt 0 ]; then sleep "$remaining"; fi
cleanup
trap - EXIT
echo "== written: $out/recording (MCAP rosbag2 of the outputs and joint_states), $out/report"
ls "$out/report"
sed -n '1,40p' "$out/report/summary.md"
