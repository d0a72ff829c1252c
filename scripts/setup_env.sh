#!/usr/bin/env bash
# Create or reuse the project venv, install the pinned dependencies, install
# aastar_ros editable and build the message packages of msgs/, aastar_interfaces and aastar_native
# into the venv prefix.
# Idempotent: each step is skipped while the hash of its inputs is unchanged.
# Usage: scripts/setup_env.sh            (venv at .venv, or $AASTAR_VENV)
set -euo pipefail

REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${AASTAR_VENV:-$REPO/.venv}"
PIP_VERSION="26.3"
# A stale guard from a parent Python process would stop the venv's ROS
# bootstrapper from setting LD_LIBRARY_PATH for the venv's libraries.
unset _ROS_WHEELS_BOOTSTRAP_COMPLETE

log() { printf '[setup] %s\n' "$*" >&2; }
die() { printf '[setup] error: %s\n' "$*" >&2; exit 1; }

# One set-up at a time per checkout: two at once would remove each other's build folders.
mkdir -p "$REPO/build"
exec 9>"$REPO/build/.setup_env.lock"
if ! flock -n 9; then
    log "waiting for another set-up of this checkout to finish"
    flock 9
fi

hash_files() {
    # Hash paths and contents of the given files, in a stable order.
    local f
    for f in "$@"; do
        printf '%s\n' "${f#"$REPO"/}"
        sha256sum <"$f"
    done | sha256sum | cut -d' ' -f1
}

# 1. The venv.
if [[ ! -x "$VENV/bin/python" ]] || ! "$VENV/bin/python" -c 'import sys' >/dev/null 2>&1; then
    PYTHON=""
    for candidate in python3.11 python3; do
        if command -v "$candidate" >/dev/null 2>&1; then PYTHON="$candidate"; break; fi
    done
    [[ -n "$PYTHON" ]] || die "no python3.11 or python3 on PATH"
    "$PYTHON" -c 'import sys; sys.exit(sys.version_info < (3, 10))' \
        || die "$PYTHON is $("$PYTHON" --version 2>&1); Python >= 3.10 is needed (3.11 preferred)"
    log "creating $VENV with $("$PYTHON" --version 2>&1)"
    rm -rf "$VENV"
    "$PYTHON" -m venv "$VENV" || die "python -m venv failed (on Debian: apt-get install python3-venv)"
fi
PY="$VENV/bin/python"
export PATH="$VENV/bin:$PATH"

# 2. Pinned dependencies and aastar_ros itself (editable).
REQ_STAMP="$VENV/.aastar_requirements.sha256"
# requirements.lock (make lock) pins every transitive dependency as well.
req_files=("$REPO/requirements.txt" "$REPO/build-requirements.txt")
constraints=()
if [[ -f "$REPO/requirements.lock" ]]; then
    req_files+=("$REPO/requirements.lock")
    constraints=(-c "$REPO/requirements.lock")
fi
req_hash="$(hash_files "${req_files[@]}" "$REPO/setup.py" "$REPO/setup.cfg" "$REPO/package.xml")-$PIP_VERSION"
if [[ "$(cat "$REQ_STAMP" 2>/dev/null)" != "$req_hash" ]]; then
    log "installing pinned requirements into $VENV"
    "$PY" -m pip install --disable-pip-version-check -q --upgrade "pip==$PIP_VERSION"
    "$PY" -m pip install --disable-pip-version-check -q "${constraints[@]}" \
        -r "$REPO/requirements.txt" -r "$REPO/build-requirements.txt"
    log "installing aastar_ros editable"
    "$PY" -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e "$REPO"
    "$PY" -m pip check >&2 || die "pip check found inconsistent dependencies"
    printf '%s\n' "$req_hash" >"$REQ_STAMP"
else
    log "requirements up to date"
fi

# build_rosidl_package NAME SOURCE_DIR HASH IMPORT_CHECK [CMAKE_ARG...]
# Build an ament_cmake + rosidl package with plain CMake and install it into the venv prefix,
# unless $VENV/.aastar_<stamp>.sha256 holds HASH (and the CMake arguments) and IMPORT_CHECK runs.
# The files of the previous install are removed first, so a deleted interface file leaves nothing behind.
build_rosidl_package() {
    local name="$1" source="$2" hash="$3" import_check="$4"
    shift 4
    hash="$hash${*:+-$(printf '%s\n' "$@" | sha256sum | cut -d' ' -f1)}"
    local stamp_name="${name#aastar_}"
    [[ "$stamp_name" == "$name" ]] && stamp_name="msgs_$name"
    local stamp="$VENV/.aastar_$stamp_name.sha256" manifest="$VENV/.aastar_$stamp_name.manifest"
    local build="$REPO/build/${source#"$REPO"/}" installed start
    if [[ "$(cat "$stamp" 2>/dev/null)" == "$hash" ]] && "$PY" -c "$import_check" >/dev/null 2>&1; then
        log "$name up to date"
        return 0
    fi
    log "building $name"
    if [[ -f "$manifest" ]]; then
        while IFS= read -r installed; do
            [[ "$installed" == "$VENV"/* ]] && rm -f "$installed"
        done <"$manifest"
        rm -f "$manifest"
    fi
    rm -rf "$build"
    mkdir -p "$build"
    start=$SECONDS
    # AMENT_PREFIX_PATH: rosidl finds the typesupport packages through the ament index.
    AMENT_PREFIX_PATH="$VENV" "$VENV/bin/cmake" -S "$source" -B "$build" \
        -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DCMAKE_PREFIX_PATH="$VENV" \
        -DPython3_EXECUTABLE="$PY" \
        -DBUILD_TESTING=OFF \
        "$@" \
        >"$build/configure.log" 2>&1 \
        || { tail -n 40 "$build/configure.log" >&2; die "cmake configure of $name failed (log: $build/configure.log)"; }
    AMENT_PREFIX_PATH="$VENV" "$VENV/bin/cmake" --build "$build" -j "$(nproc)" >"$build/build.log" 2>&1 \
        || { tail -n 40 "$build/build.log" >&2; die "build of $name failed (log: $build/build.log)"; }
    "$VENV/bin/cmake" --install "$build" >"$build/install.log" 2>&1 \
        || { tail -n 40 "$build/install.log" >&2; die "install of $name failed (log: $build/install.log)"; }
    cp "$build/install_manifest.txt" "$manifest"
    "$PY" -c "$import_check" || die "$name was installed but does not import"
    printf '%s\n' "$hash" >"$stamp"
    log "$name built in $((SECONDS - start)) s"
}

# 3. The message packages of msgs/ that no wheel provides (moveit_msgs and what it needs,
# control_msgs), in dependency order. A package's hash covers its files, the shared CMake
# helpers and the hash of the package before it, so a changed dependency rebuilds its dependents.
# AASTAR_MSGS_PYTHON_ONLY: only rclpy uses them here, so rosidl's C++ generators and typesupports
# are left out (moveit_msgs: about 2 instead of 5.5 minutes on 2 cores; see docs/setup.md).
# What generated code depends on: the installed ROS wheels, the build tools and numpy (the Python
# extensions compile against its headers), exactly as installed; other requirements do not count.
msgs_chain="$("$PY" - <<'PY'
import hashlib, importlib.metadata as md, sys
tools = {"numpy", "cmake", "empy", "lark-parser", "catkin-pkg", "setuptools"}
names = sorted({f"{d.metadata['Name'].lower()}=={d.version}" for d in md.distributions()
                if d.metadata["Name"].lower().startswith("ros-") or d.metadata["Name"].lower() in tools})
print(hashlib.sha256("\n".join([sys.version, sys.prefix, *names]).encode()).hexdigest())
PY
)"
for msgs_package in object_recognition_msgs octomap_msgs control_msgs moveit_msgs; do
    case "$msgs_package" in
        object_recognition_msgs) msgs_import='from object_recognition_msgs.msg import ObjectType; from object_recognition_msgs.action import ObjectRecognition' ;;
        octomap_msgs) msgs_import='from octomap_msgs.msg import Octomap; from octomap_msgs.srv import GetOctomap' ;;
        control_msgs) msgs_import='from control_msgs.action import FollowJointTrajectory, GripperCommand; from control_msgs.msg import JointJog' ;;
        moveit_msgs) msgs_import='from moveit_msgs.srv import GetMotionPlan; from moveit_msgs.action import MoveGroup, ExecuteTrajectory' ;;
    esac
    mapfile -t msgs_files < <(find "$REPO/msgs/cmake" "$REPO/msgs/$msgs_package" -type f | LC_ALL=C sort)
    msgs_chain="$(printf '%s\n' "$(hash_files "${msgs_files[@]}")" "$msgs_chain" | sha256sum | cut -d' ' -f1)"
    build_rosidl_package "$msgs_package" "$REPO/msgs/$msgs_package" "$msgs_chain" "$msgs_import" \
        -DAASTAR_MSGS_PYTHON_ONLY=ON
done

# 4. aastar_interfaces, built the same way (C and Python only: its requests carry moveit_msgs/Constraints).
mapfile -t if_files < <(find "$REPO/interfaces" -type f | LC_ALL=C sort)
build_rosidl_package aastar_interfaces "$REPO/interfaces" "$(hash_files "${if_files[@]}")-$msgs_chain" \
    'from aastar_interfaces.srv import PlanPath, PlanToPose, SetObstacles; from aastar_interfaces.action import PlanPath, PlanToPose' \
    -DAASTAR_MSGS_PYTHON_ONLY=ON

# 5. aastar_native, the compiled search and checks, built with plain CMake into the venv prefix (about 1.5 min).
NATIVE_STAMP="$VENV/.aastar_native.sha256"
mapfile -t native_files < <(find "$REPO/native" -type f | LC_ALL=C sort)
native_hash="$(hash_files "${native_files[@]}")-$req_hash-$VENV"
native_import='from aastar_native import _search, _robot'
if [[ "$(cat "$NATIVE_STAMP" 2>/dev/null)" != "$native_hash" ]] || ! "$PY" -c "$native_import" >/dev/null 2>&1; then
    log "building aastar_native"
    BUILD="$REPO/build/native"
    MANIFEST="$VENV/.aastar_native.manifest"
    if [[ -f "$MANIFEST" ]]; then
        while IFS= read -r installed; do
            [[ "$installed" == "$VENV"/* ]] && rm -f "$installed"
        done <"$MANIFEST"
        rm -f "$MANIFEST"
    fi
    rm -rf "$BUILD"
    mkdir -p "$BUILD"
    start=$SECONDS
    AMENT_PREFIX_PATH="$VENV" "$VENV/bin/cmake" -S "$REPO/native" -B "$BUILD" \
        -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DCMAKE_PREFIX_PATH="$VENV" \
        -DPython_EXECUTABLE="$PY" \
        -Wno-dev \
        >"$BUILD/configure.log" 2>&1 \
        || { tail -n 40 "$BUILD/configure.log" >&2; die "cmake configure of native/ failed (log: $BUILD/configure.log)"; }
    "$VENV/bin/cmake" --build "$BUILD" -j "$(nproc)" >"$BUILD/build.log" 2>&1 \
        || { tail -n 40 "$BUILD/build.log" >&2; die "build of native/ failed (log: $BUILD/build.log)"; }
    "$VENV/bin/cmake" --install "$BUILD" >"$BUILD/install.log" 2>&1 \
        || { tail -n 40 "$BUILD/install.log" >&2; die "install of native/ failed (log: $BUILD/install.log)"; }
    cp "$BUILD/install_manifest.txt" "$MANIFEST"
    "$PY" -c "$native_import" || die "aastar_native was installed but does not import"
    printf '%s\n' "$native_hash" >"$NATIVE_STAMP"
    log "aastar_native built in $((SECONDS - start)) s"
else
    log "aastar_native up to date"
fi

"$PY" -c "import aastar_ros, aastar_interfaces.srv, aastar_native._search, moveit_msgs.srv, control_msgs.action" \
    || die "aastar_ros, aastar_interfaces, aastar_native or the msgs/ packages do not import from $VENV"
log "ready: $VENV"
