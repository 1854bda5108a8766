#!/usr/bin/env bash
# heli: install the genuine ROS 2 Jazzy command-line tools (ros2cli, launch, launch_ros, rosidl_runtime_py,
# composition_interfaces) from a folder of their unmodified sources. They are test tools here: PyPI has
# no wheels of them, the project runs without them, and only the tests of heli_bringup/test/test_ros2_tools.py
# use them (CI installs them first). A full ROS 2 install has them already.
#
#   scripts/install_ros2_tools.sh SOURCE_DIR      (or ./heli tools SOURCE_DIR)
#
# SOURCE_DIR holds launch/, launch_ros/, ros2cli/, rosidl_runtime_py/ and rcl_interfaces/composition_interfaces
# as in their upstream repositories. What it does:
# - runs scripts/setup.sh (venv and workspace; skipped in a second when nothing changed);
# - installs nftables from Debian when `nft` is missing and apt-get is there (the lossy-link test of
#   test_netns_stack.py drops datagrams with it; as root only, else it says how);
# - copies SOURCE_DIR to a scratch folder (pip builds in place, and the source folder may be read-only);
# - `pip install --no-deps --no-build-isolation` of every Python package found there (each has a setup.py)
#   into .venv; their run-time dependencies (wheel, osrf-pycommon, psutil, lark, pyyaml, ...) are pinned in
#   requirements.lock. launch_testing and launch_testing_ros are left out: their pytest plugins declare
#   the py.path `path` hook argument that pytest 9 removed, and pytest refuses to start with them installed
#   ("Argument(s) {'path'} are declared in the hookimpl but can not be found in the hookspec");
# - builds composition_interfaces (a rosidl package that launch_ros imports) with colcon and the CMake
#   options of the workspace (read from the colcon defaults that scripts/setup.sh writes) into
#   .ros2_tools/install, which scripts/env.sh puts on the environment when it exists.
# Each step is skipped when its stamp (the sha256 of its sources and of this script) is unchanged.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
VENV="$ROOT/.venv"
WS="$ROOT/ros2_ws"
TOOLS="$ROOT/.ros2_tools"
PIP_STAMP="$VENV/.heli-ros2-tools.sha256"
BUILD_STAMP="$TOOLS/install/.heli-ros2-tools-build.sha256"
# Python packages installed from SOURCE_DIR; everything with a setup.py except these.
SKIPPED_PACKAGES=(launch_testing launch_testing_ros)
INTERFACES=rcl_interfaces/composition_interfaces

t_start=$SECONDS
say() { printf 'heli tools: %s\n' "$*"; }
fail() { printf 'heli tools: %s\n' "$*" >&2; exit 1; }

[[ $# -eq 1 ]] || fail "usage: scripts/install_ros2_tools.sh SOURCE_DIR (the upstream sources of launch, launch_ros, \
ros2cli, rosidl_runtime_py, rcl_interfaces)"
[[ -d "$1" ]] || fail "SOURCE_DIR $1: no such directory"
SRC="$(cd "$1" && pwd -P)"
for sub in launch/launch launch_ros/launch_ros launch_ros/ros2launch ros2cli/ros2cli rosidl_runtime_py "$INTERFACES"; do
  [[ -d "$SRC/$sub" ]] || fail "SOURCE_DIR $SRC: no $sub/ in it (expected the upstream Jazzy sources)"
done

bash "$ROOT/scripts/setup.sh"
if ! command -v nft >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "heli tools: installing nftables (apt-get) for the lossy-link test" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nftables >/dev/null \
      || { apt-get update >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends nftables >/dev/null; } \
      || echo "heli tools: nftables could not be installed; the lossy-link test will be skipped" >&2
  else
    echo "heli tools: nft (nftables) not found; install it with: apt-get install -y nftables (the lossy-link test needs it)" >&2
  fi
fi

tree_hash() {  # <dir> [<dir> ...]: sha256 over the relative paths and contents of every file, and this script
  {
    for dir in "$@"; do
      (cd "$dir" && find . -type d \( -name build -o -name '*.egg-info' -o -name __pycache__ \) -prune \
          -o -type f -print0 | LC_ALL=C sort -z | xargs -0 -r sha256sum)
    done
    sha256sum <"${BASH_SOURCE[0]}"
  } | sha256sum | cut -d' ' -f1
}

# Python packages: directories with a setup.py, minus the skipped ones, in a stable order.
packages=()
while IFS= read -r -d '' setup_py; do
  dir="$(dirname "$setup_py")"
  name="$(basename "$dir")"
  skip=0
  for s in "${SKIPPED_PACKAGES[@]}"; do [[ "$name" == "$s" ]] && skip=1; done
  [[ $skip -eq 0 ]] && packages+=("./${dir#"$SRC"/}")
done < <(find "$SRC" -name setup.py -not -path '*/build/*' -print0 | LC_ALL=C sort -z)
[[ ${#packages[@]} -gt 0 ]] || fail "SOURCE_DIR $SRC: no Python package (setup.py) found"

scratch="$(mktemp -d "${TMPDIR:-/tmp}/heli-ros2-tools.XXXXXX")"
trap 'rm -rf "$scratch"' EXIT
copy_sources() {  # <relative dir>...: into $scratch/src, writable
  local rel
  for rel in "$@"; do
    mkdir -p "$scratch/src/$(dirname "$rel")"
    cp -r "$SRC/$rel" "$scratch/src/$rel"
  done
  chmod -R u+w "$scratch/src"
}

# ---- Python packages into the venv (shared by every checkout that links it: one installer at a time) ----
# flock(1) where present (util-linux), as scripts/setup.sh: without it, one run at a time is up to the caller.
lock() { command -v flock >/dev/null 2>&1 && flock "$@" || true; }
exec 8>"/tmp/heli-ros2-tools-$(printf '%s' "$(readlink -f "$VENV")" | sha256sum | cut -c1-16).lock"
lock 8
pip_sha="$(tree_hash "${packages[@]/#/$SRC/}")"
pip_note="Python tools up to date"
# The entry points' interpreter must exist: a venv reached through a since-removed link leaves scripts
# whose first line names a python that is gone.
entry_python="$( { head -n 1 "$VENV/bin/ros2" 2>/dev/null || true; } | sed -n 's/^#!//p')"
if [[ "$(cat "$PIP_STAMP" 2>/dev/null || true)" != "$pip_sha" || ! -x "$VENV/bin/ros2" || ! -x "$entry_python" ]]; then
  copy_sources "${packages[@]}"
  pip_log="$scratch/pip.log"
  t0=$SECONDS
  # Through the venv's resolved path, so that the scripts' first line does not depend on a link to it.
  if ! (cd "$scratch/src" && "$(readlink -f "$VENV")/bin/python" -m pip install --disable-pip-version-check --no-input -q \
        --no-deps --no-build-isolation --force-reinstall "${packages[@]}") >"$pip_log" 2>&1; then
    tail -n 40 "$pip_log" >&2
    fail "pip install of the tools failed (packages: ${packages[*]})"
  fi
  printf '%s\n' "$pip_sha" >"$PIP_STAMP"
  pip_note="${#packages[@]} Python packages installed in $((SECONDS - t0)) s"
fi
lock -u 8

# ---- composition_interfaces, built like the workspace's interface package ----------------------------
exec 9>"/tmp/heli-ros2-tools-$(printf '%s' "$ROOT" | sha256sum | cut -c1-16).lock"
lock 9
defaults="$WS/build/colcon_defaults.yaml"
[[ -f "$defaults" ]] || fail "$defaults missing: scripts/setup.sh should have written it"
build_sha="$( { tree_hash "$SRC/$INTERFACES"; cat "$defaults"; } | sha256sum | cut -d' ' -f1)"
build_note="composition_interfaces up to date"
if [[ ! -f "$TOOLS/install/local_setup.bash" || "$(cat "$BUILD_STAMP" 2>/dev/null || true)" != "$build_sha" ]]; then
  copy_sources "$INTERFACES"
  rm -rf "$TOOLS"
  mkdir -p "$TOOLS"
  # The workspace's CMake options, in a defaults file of its own (copied install: the build is scratch).
  "$VENV/bin/python" - "$defaults" "$scratch" "$TOOLS/install" >"$scratch/colcon_defaults.yaml" <<'EOF'
import sys
import yaml
with open(sys.argv[1]) as f:
    workspace = yaml.safe_load(f)
scratch, install = sys.argv[2], sys.argv[3]
print(yaml.safe_dump({
    '': {'log-base': f'{scratch}/log'},
    'build': {'base-paths': [f'{scratch}/src'], 'build-base': f'{scratch}/build', 'install-base': install,
              'cmake-args': workspace['build']['cmake-args']},
}))
EOF
  build_log="$TOOLS/colcon-build.log"
  t0=$SECONDS
  # Only the venv on the environment (not this workspace nor an earlier tools prefix), as scripts/setup.sh
  # builds the workspace.
  if ! (env -u AMENT_PREFIX_PATH -u CMAKE_PREFIX_PATH -u COLCON_PREFIX_PATH -u PYTHONPATH \
          VIRTUAL_ENV="$VENV" PATH="$VENV/bin:$PATH" AMENT_PREFIX_PATH="$VENV" \
          COLCON_DEFAULTS_FILE="$scratch/colcon_defaults.yaml" \
          colcon build --packages-select composition_interfaces) >"$build_log" 2>&1; then
    tail -n 60 "$build_log" >&2
    fail "colcon build of composition_interfaces failed (log: $build_log)"
  fi
  printf '%s\n' "$build_sha" >"$BUILD_STAMP"
  build_note="composition_interfaces built in $((SECONDS - t0)) s"
fi

say "OK ($pip_note; $build_note; total $((SECONDS - t_start)) s). In a shell: source scripts/env.sh; ros2 --help"
