#!/usr/bin/env bash
# Run every benchmark of bench/ and keep the output.
#
#   bash bench/run_all.sh [--quick]
#
# --quick: a smoke run (a few minutes); without it the full run takes about 15 minutes.
# Runs, in order: bench_core.py, bench_messages.py (message fill before/after), bench_callback.py
# (the node's joint_states callback against the relay's, in process), bench_live.py
# (node vs null relay; with cProfile dumps of both, on both executors, when full),
# then executor_sim_time.py and the other benchmarks: bench_process_bag.py, estimator_accuracy.py, soak.py.
# Output goes to the terminal and to ${BENCH_OUT:-/tmp/manip_kinematics_bench}/<date>/ (core.txt,
# messages.txt, callback.txt, live.txt, *.json, cProfile dumps of node and relay).
# Speed figures are only comparable within one run: run on a quiet machine and read the ratios.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/.." && pwd)"
python="$root/.venv/bin/python"
[[ -x "$python" ]] || { echo "run_all.sh: $python not found (bash scripts/setup.sh creates it)" >&2; exit 1; }

quick=()
for arg in "$@"; do
  case "$arg" in
    --quick) quick=(--quick) ;;
    -h|--help) sed -n '2,8p' "${BASH_SOURCE[0]}"; exit 0 ;;
    *) echo "run_all.sh: unknown argument $arg" >&2; exit 2 ;;
  esac
done

# DDS isolation: discovery on this host only, and a domain of our own for this run.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${BENCH_ROS_DOMAIN_ID:-$(( (RANDOM % 100) + 1 ))}"

out="${BENCH_OUT:-/tmp/manip_kinematics_bench}/$(date -u +%Y%m%d-%H%M%S)"
mkdir -p "$out"
cd "$root"
echo "results: $out  (ROS_DOMAIN_ID=$ROS_DOMAIN_ID)"

"$python" bench/bench_core.py "${quick[@]}" --json "$out/core.json" | tee "$out/core.txt"
"$python" bench/bench_messages.py "${quick[@]}" --json "$out/messages.json" | tee "$out/messages.txt"
"$python" bench/bench_callback.py "${quick[@]}" --json "$out/callback.json" 2>&1 | grep -v '^\[INFO\]' | tee "$out/callback.txt"
profile=()
[[ ${#quick[@]} -eq 0 ]] && profile=(--profile-dir "$out/profiles")
"$python" bench/bench_live.py "${quick[@]}" "${profile[@]}" --json "$out/live.json" | tee "$out/live.txt"

# The other benchmarks of bench/ (their own targets; a missed target does not stop this script).
if [[ ${#quick[@]} -eq 0 ]]; then bag_samples=300000; accuracy=(); soak_s=120; else bag_samples=30000; accuracy=(--duration 1); soak_s=10; fi
"$python" bench/executor_sim_time.py | tee "$out/executor_sim_time.txt" || echo "executor_sim_time.py exited $?"
"$python" bench/bench_process_bag.py --samples "$bag_samples" | tee "$out/process_bag.txt" || echo "bench_process_bag.py exited $?"
"$python" bench/estimator_accuracy.py "${accuracy[@]}" | tee "$out/estimator_accuracy.txt" || echo "estimator_accuracy.py exited $?"
"$python" bench/soak.py --duration "$soak_s" --description ur5e | tee "$out/soak.txt" || echo "soak.py exited $?"
