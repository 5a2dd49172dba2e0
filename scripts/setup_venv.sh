#!/usr/bin/env bash
# Create or update .venv: pinned dependencies, the interfaces of muppet3d_ros
# (msg/) built into the venv prefix, and muppet3d_ros installed editable.
# Each step is skipped when its inputs have not changed since it last ran.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
VENV=$ROOT/.venv
STAMPS=$VENV/.stamps

pick_python() {
  # Jazzy on Ubuntu 24.04 runs Python 3.12; pyenv's shim only runs it when selected.
  if command -v pyenv >/dev/null 2>&1 && [ -x "$(pyenv root)/versions/3.12.1/bin/python3.12" ]; then
    echo "$(pyenv root)/versions/3.12.1/bin/python3.12"
  elif command -v python3.12 >/dev/null 2>&1 && python3.12 -V >/dev/null 2>&1; then
    command -v python3.12
  else
    command -v python3
  fi
}

step_needed() {  # step_needed NAME FILES... : true when the files changed since NAME last ran
  local name=$1; shift
  local sum
  sum=$(cat "$@" | sha256sum | cut -d' ' -f1)
  [ "$(cat "$STAMPS/$name" 2>/dev/null)" != "$sum" ]
}
step_done() {
  local name=$1; shift
  cat "$@" | sha256sum | cut -d' ' -f1 > "$STAMPS/$name"
}

NEW_VENV=
if [ ! -x "$VENV/bin/python" ]; then
  NEW_VENV=1
  PY=$(pick_python)
  echo "[setup] creating .venv with $($PY -V)"
  "$PY" -m venv "$VENV"
fi
mkdir -p "$STAMPS" build
# The venv holds the package.xml of every ROS package it installed; keep
# colcon's crawl of this workspace out of it and out of our own build tree.
touch "$VENV/COLCON_IGNORE" build/COLCON_IGNORE
PIP="$VENV/bin/python -m pip --disable-pip-version-check"

free_mb() { df -Pm "$1" | awk 'NR == 2 { print $4 }'; }

# A first install fills about 7 GB of .venv (torch's CUDA libraries, needed even
# on CPU) and holds about 3 GB of downloaded wheels in the temporary directory
# until pip is done: measured at 9.9 GB on one fresh clone. pip's own message
# when the disk fills names neither, so check first and say what to free.
check_disk_for_first_install() {
  local tmp=${TMPDIR:-/tmp} need_venv=7500 need_tmp=3000
  if [ "$(stat -c %d "$VENV")" = "$(stat -c %d "$tmp")" ]; then
    need_venv=$((need_venv + need_tmp)); need_tmp=0
  fi
  local have_venv have_tmp
  have_venv=$(free_mb "$VENV"); have_tmp=$(free_mb "$tmp")
  if [ "$have_venv" -lt "$need_venv" ] || [ "$have_tmp" -lt "$need_tmp" ]; then
    echo "[setup] error: not enough free disk for the first install of the dependencies." >&2
    if [ "$need_tmp" -eq 0 ]; then
      echo "[setup]   needed: $need_venv MB on the file system of $VENV and $tmp (TMPDIR); free: $have_venv MB" >&2
    else
      echo "[setup]   needed: $need_venv MB beside $VENV and $need_tmp MB in $tmp (TMPDIR); free: $have_venv and $have_tmp MB" >&2
    fi
    echo "[setup] Free some space (an old clone's .venv is about 7 GB) or point TMPDIR at a larger disk, then run make again." >&2
    rm -rf "$VENV"  # only the bare venv made above, so the next run checks again
    exit 1
  fi
}

if step_needed deps requirements.txt requirements-nodeps.txt constraints.txt; then
  [ -z "$NEW_VENV" ] || check_disk_for_first_install
  echo "[setup] installing pinned dependencies (first time: a few minutes, torch is large)"
  $PIP install -q --upgrade pip
  $PIP install -q -r requirements.txt -c constraints.txt
  $PIP install -q --no-deps -r requirements-nodeps.txt -c constraints.txt
  step_done deps requirements.txt requirements-nodeps.txt constraints.txt
  rm -f "$STAMPS/msgs" "$STAMPS/tf2_msgs"
fi

build_interfaces() {  # build_interfaces NAME SOURCE_DIR [CMAKE_ARGS...] : CMake-build and install into the venv
  local name=$1 src=$2; shift 2
  echo "[setup] building $name into .venv"
  PYINC=$("$VENV/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')
  NPINC=$("$VENV/bin/python" -c 'import numpy; print(numpy.get_include())')
  # The ROS message wheels export CMake include directories of the machine
  # that built them (/opt/python/cp3XX-cp3XX/...), and CMake refuses to
  # generate with paths that do not exist. Point them at this venv's Python
  # and numpy headers; only the venv's own copies of those files change.
  { grep -rlE '/opt/python/cp3[0-9]+-cp3[0-9]+' "$VENV/share" --include='*.cmake' || true; } |
    xargs -r sed -i -E \
      -e "s#/opt/python/cp3[0-9]+-cp3[0-9]+/lib/python3\.[0-9]+/site-packages/numpy/_core/include#$NPINC#g" \
      -e "s#/opt/python/cp3[0-9]+-cp3[0-9]+/include/python3\.[0-9]+#$PYINC#g"
  rm -rf "build/$name"
  cmake -S "$src" -B "build/$name" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
    -DCMAKE_INSTALL_PREFIX="$VENV" -DCMAKE_PREFIX_PATH="$VENV" \
    -DPython3_EXECUTABLE="$VENV/bin/python" "$@" >"build/$name.log" 2>&1 ||
    { tail -40 "build/$name.log"; exit 1; }
  cmake --build "build/$name" --target install -j "$(nproc)" >>"build/$name.log" 2>&1 ||
    { tail -40 "build/$name.log"; exit 1; }
}

# The root package's interfaces only (muppet3d_ros/msg/... in site-packages,
# typesupport libraries in lib/, .msg files in share/muppet3d_ros/msg); the
# Python code is the editable install below. CMakeLists.txt explains the
# site-packages/muppet3d_ros/__init__.py it writes for that.
MSG_FILES=(CMakeLists.txt package.xml msg/*.msg)
if step_needed msgs "${MSG_FILES[@]}"; then
  # A venv may hold an earlier, separate muppet3d_msgs interface package:
  # remove it, so only one package provides these messages.
  rm -rf "$VENV"/share/muppet3d_msgs "$VENV"/include/muppet3d_msgs "$VENV"/lib/libmuppet3d_msgs__* \
    "$VENV"/lib/python3*/site-packages/muppet3d_msgs "$VENV"/lib/python3*/site-packages/muppet3d_msgs-*.egg-info
  find "$VENV/share/ament_index/resource_index" -name muppet3d_msgs -delete 2>/dev/null || true
  build_interfaces muppet3d_ros . -DMUPPET3D_INTERFACES_ONLY=ON
  step_done msgs "${MSG_FILES[@]}"
fi

# tf2_msgs has no wheel, and /tf_static (the cameras' frames, in our bags too)
# is a tf2_msgs/TFMessage. Its definition is Jazzy's, field for field, so the
# type hash matches a ROS install's; only TFMessage is built (tf2_msgs' error
# message, service and action are not used here). The sources live under
# build/ (colcon-ignored), so no workspace ever sees a second tf2_msgs package.
TF2=build/tf2_msgs_src
mkdir -p "$TF2/msg"
echo 'geometry_msgs/TransformStamped[] transforms' >"$TF2/msg/TFMessage.msg"
cat >"$TF2/package.xml" <<'XML'
<?xml version="1.0"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>tf2_msgs/TFMessage only, for venvs without a ROS install.</description>
  <maintainer email="muppet3d@example.org">muppet3d_ros maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
XML
cat >"$TF2/CMakeLists.txt" <<'CMAKE'
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
CMAKE
TF2_FILES=("$TF2/CMakeLists.txt" "$TF2/package.xml" "$TF2/msg/TFMessage.msg")
if step_needed tf2_msgs "${TF2_FILES[@]}"; then
  build_interfaces tf2_msgs "$TF2"
  step_done tf2_msgs "${TF2_FILES[@]}"
fi

if step_needed pkg setup.py setup.cfg package.xml; then
  echo "[setup] installing muppet3d_ros (editable)"
  $PIP install -q --no-deps --no-build-isolation -e .
  step_done pkg setup.py setup.cfg package.xml
fi
