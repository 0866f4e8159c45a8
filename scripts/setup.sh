#!/usr/bin/env bash
# Set up a virtual environment with one supported stack's pinned dependencies and the package
# (editable). Idempotent: a second run only checks its stamp.
#   bash scripts/setup.sh [latest|noble]      (or MANIP_KINEMATICS_STACK=latest|noble)
# latest (default): requirements/runtime.txt + test.txt under lock.txt, python3, venv .venv
# noble: Ubuntu 24.04's Python stack, requirements/noble.txt under noble-lock.txt, Python 3.12,
#        venv .venv-noble. A machine without Python 3.12 fails here, saying so.
# MANIP_KINEMATICS_VENV overrides the venv folder. Prints nothing but errors when up to date.
# tf2_msgs (no wheel) is built into the venv from the rosidl wheels (scripts/build_tf2_msgs.py).
# Only a venv this script made is ever (re)created or installed into: it writes a marker file into
# each venv it creates (a venv from before the marker carries its stamp, which counts as one). A
# folder that exists, is not empty and has neither is refused, untouched.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
stack="${1:-${MANIP_KINEMATICS_STACK:-latest}}"
req="$root/requirements"
case "$stack" in
  latest)
    venv="${MANIP_KINEMATICS_VENV:-$root/.venv}"
    inputs=("$req/runtime.txt" "$req/test.txt" "$req/lock.txt")
    install=(-c "$req/lock.txt" -r "$req/test.txt")
    want_python=""
    ;;
  noble)
    venv="${MANIP_KINEMATICS_VENV:-$root/.venv-noble}"
    inputs=("$req/noble.txt" "$req/noble-lock.txt")
    install=(-c "$req/noble-lock.txt" -r "$req/noble.txt")
    want_python="3.12"
    ;;
  *)
    echo "setup.sh: unknown stack '$stack' (choose latest or noble)" >&2
    exit 2
    ;;
esac
stamp="$venv/.manip_kinematics_setup"
marker="$venv/.manip_kinematics_venv"
# Refuse a folder that holds anything but has neither mark (bash globs: no `ls` needed).
foreign=()
if [ ! -f "$marker" ] && [ ! -f "$stamp" ]; then
  if [ -d "$venv" ]; then
    shopt -s nullglob dotglob; foreign=("$venv"/*); shopt -u nullglob dotglob
  elif [ -e "$venv" ] || [ -L "$venv" ]; then
    foreign=("$venv")
  fi
fi
if [ "${#foreign[@]}" -gt 0 ]; then
  echo "setup.sh: $venv exists and was not made by setup.sh (it has no ${marker##*/}):" \
       "not creating or installing anything there." >&2
  echo "setup.sh: set MANIP_KINEMATICS_VENV to a new or empty folder, or remove $venv" \
       "yourself; to run demo.sh or run_tests.sh on an environment you keep," \
       "set MANIP_KINEMATICS_SKIP_SETUP=1." >&2
  exit 3
fi
want="$(cat "${inputs[@]}" "$root/setup.py" "$root/manip_kinematics/compiled/"*.[ch] \
  "$root/scripts/build_tf2_msgs.py" | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/python" ]; then
  exit 0
fi

# The interpreter: python3 for latest; for noble a working Python 3.12, on PATH or under pyenv.
find_python() {
  local version="$1" candidate
  local pyenv="${PYENV_ROOT:-$HOME/.pyenv}"
  for candidate in "python$version" "$pyenv"/versions/"$version"*/bin/"python$version"; do
    # A pyenv shim exists on PATH even where it cannot run: try it, do not trust `command -v`.
    if "$candidate" -c "import sys; sys.exit('%d.%d' % sys.version_info[:2] != '$version')" \
        >/dev/null 2>&1; then
      command -v "$candidate"
      return 0
    fi
  done
  return 1
}
if [ -n "$want_python" ]; then
  if ! python="$(find_python "$want_python")"; then
    echo "setup.sh: the '$stack' stack needs Python $want_python, and none runs on this" \
         "machine (looked for python$want_python on PATH and in" \
         "${PYENV_ROOT:-$HOME/.pyenv}/versions)." >&2
    echo "setup.sh: install it (Ubuntu 24.04: python3 is 3.12; pyenv: pyenv install 3.12)." >&2
    exit 1
  fi
else
  python="python3"
fi

mkdir -p "$venv"
echo "made by manip_kinematics scripts/setup.sh" > "$marker"
"$python" -m venv "$venv"
pip_install() {
  # pip warns about every missing local index folder of this machine's pip config: keep it quiet.
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" \
    2> >(grep -v "^WARNING: Location" >&2)
}
pip_install "${install[@]}"
pip_install --no-deps --no-build-isolation -e "$root"
# TF: tf2_msgs has no wheel. Its TFMessage is built from its interface definition with the rosidl
# wheels just installed, into $venv/manip_kinematics_tf2_msgs (scripts/build_tf2_msgs.py, ~10 s,
# gcc and g++). Without it the node runs and says which frames it cannot publish on TF.
if ! "$venv/bin/python" "$root/scripts/build_tf2_msgs.py" --install; then
  echo "setup.sh: tf2_msgs was not built (reason above): the node will publish no TF frames" \
       "until it is ($venv/bin/python scripts/build_tf2_msgs.py --install builds it)." >&2
fi
echo "$want" > "$stamp"
echo "environment ready ($stack stack, $("$venv/bin/python" --version)): $venv"
