#!/usr/bin/env bash
# Create or reuse the project venv, install the pinned dependencies, install
# aastar_ros editable and build aastar_interfaces and aastar_native into the venv prefix.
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

# 3. aastar_interfaces, built with plain CMake into the venv prefix.
IF_STAMP="$VENV/.aastar_interfaces.sha256"
mapfile -t if_files < <(find "$REPO/interfaces" -type f | LC_ALL=C sort)
if_hash="$(hash_files "${if_files[@]}")-$req_hash-$VENV"
interfaces_import='from aastar_interfaces.srv import PlanPath, PlanToPose, SetObstacles; from aastar_interfaces.action import PlanPath, PlanToPose'
if [[ "$(cat "$IF_STAMP" 2>/dev/null)" != "$if_hash" ]] || ! "$PY" -c "$interfaces_import" >/dev/null 2>&1; then
    log "building aastar_interfaces"
    BUILD="$REPO/build/interfaces"
    MANIFEST="$VENV/.aastar_interfaces.manifest"
    # Remove the previous install first, so a deleted .srv leaves nothing behind.
    if [[ -f "$MANIFEST" ]]; then
        while IFS= read -r installed; do
            [[ "$installed" == "$VENV"/* ]] && rm -f "$installed"
        done <"$MANIFEST"
        rm -f "$MANIFEST"
    fi
    rm -rf "$BUILD"
    mkdir -p "$BUILD"
    start=$SECONDS
    # AMENT_PREFIX_PATH: rosidl finds the typesupport packages through the ament index.
    AMENT_PREFIX_PATH="$VENV" "$VENV/bin/cmake" -S "$REPO/interfaces" -B "$BUILD" \
        -DCMAKE_BUILD_TYPE=Release \
        -DCMAKE_INSTALL_PREFIX="$VENV" \
        -DCMAKE_PREFIX_PATH="$VENV" \
        -DPython3_EXECUTABLE="$PY" \
        -DBUILD_TESTING=OFF \
        >"$BUILD/configure.log" 2>&1 \
        || { tail -n 40 "$BUILD/configure.log" >&2; die "cmake configure of interfaces/ failed (log: $BUILD/configure.log)"; }
    AMENT_PREFIX_PATH="$VENV" "$VENV/bin/cmake" --build "$BUILD" -j "$(nproc)" >"$BUILD/build.log" 2>&1 \
        || { tail -n 40 "$BUILD/build.log" >&2; die "build of interfaces/ failed (log: $BUILD/build.log)"; }
    "$VENV/bin/cmake" --install "$BUILD" >"$BUILD/install.log" 2>&1 \
        || { tail -n 40 "$BUILD/install.log" >&2; die "install of interfaces/ failed (log: $BUILD/install.log)"; }
    cp "$BUILD/install_manifest.txt" "$MANIFEST"
    "$PY" -c "$interfaces_import" || die "aastar_interfaces was installed but does not import"
    printf '%s\n' "$if_hash" >"$IF_STAMP"
    log "aastar_interfaces built in $((SECONDS - start)) s"
else
    log "aastar_interfaces up to date"
fi

# 4. aastar_native, the compiled search and checks, built with plain CMake into the venv prefix (about 1.5 min).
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

"$PY" -c "import aastar_ros, aastar_interfaces.srv, aastar_native._search" \
    || die "aastar_ros, aastar_interfaces or aastar_native does not import from $VENV"
log "ready: $VENV"
