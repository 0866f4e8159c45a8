#!/usr/bin/env bash
# Set up a virtual environment in .venv with the pinned dependencies and the package (editable).
# Idempotent: a second run only checks. Usage: bash scripts/setup.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${MANIP_KINEMATICS_VENV:-$root/.venv}"
stamp="$venv/.manip_kinematics_setup"
want="$(cat "$root/requirements/"*.txt "$root/setup.py" "$root/manip_kinematics/"*.c | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ]; then
  exit 0
fi
python3 -m venv "$venv"
pip_install() {
  # pip warns about every missing local index folder of this machine's pip config: keep it quiet.
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" 2> >(grep -v "^WARNING: Location" >&2)
}
pip_install -c "$root/requirements/lock.txt" -r "$root/requirements/test.txt"
pip_install --no-deps --no-build-isolation -e "$root"
echo "$want" > "$stamp"
echo "environment ready: $venv"
