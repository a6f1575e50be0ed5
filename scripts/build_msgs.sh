#!/usr/bin/env bash
# Builds the project's ROS 2 message package (interfaces/rulelang_msgs) from the Jazzy PyPI
# wheels in the venv and installs it into PREFIX. Usage: build_msgs.sh VENV PREFIX
# (the Makefile passes .venv and .venv/rulelang_msgs). Idempotent; ~30 s for the package.
#
# How the result is found afterwards: the Makefile exports AMENT_PREFIX_PATH, LD_LIBRARY_PATH and
# PYTHONPATH for PREFIX; console scripts and tests run outside make find it through
# dispatcher/ros/env.py, which sets the same variables (and re-executes once if the dynamic
# loader has to see a new LD_LIBRARY_PATH). See that module's docstring.
set -euo pipefail

VENV=${1:?usage: build_msgs.sh VENV PREFIX}
PREFIX=${2:?usage: build_msgs.sh VENV PREFIX}
HERE=$(cd "$(dirname "$0")/.." && pwd)
VENV=$(cd "$VENV" && pwd)
mkdir -p "$PREFIX"
PREFIX=$(cd "$PREFIX" && pwd)
SRC="$HERE/interfaces/rulelang_msgs"
BUILD="$HERE/build/rulelang_msgs"

for tool in cmake make cc; do
    command -v "$tool" >/dev/null || { echo "build_msgs.sh: '$tool' is needed to build the messages" >&2; exit 2; }
done
PY="$VENV/bin/python"
"$PY" -c 'import rosidl_adapter, ament_package, catkin_pkg' 2>/dev/null || {
    echo "build_msgs.sh: the venv lacks the ROS build wheels; run pip install -e '.[ros,rosbuild,dev]'" >&2
    exit 2
}

# The wheels install CMake config files and the rosidl generators under the venv prefix.
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export PATH="$VENV/bin:$PATH"

# A stale cache from another checkout (or another prefix) makes cmake refuse; start clean then.
if [ -f "$BUILD/CMakeCache.txt" ] && ! grep -q "CMAKE_INSTALL_PREFIX:PATH=$PREFIX\$" "$BUILD/CMakeCache.txt"; then
    rm -rf "$BUILD"
fi
mkdir -p "$(dirname "$BUILD")"
cmake -S "$SRC" -B "$BUILD" -DCMAKE_INSTALL_PREFIX="$PREFIX" -DPython3_EXECUTABLE="$PY" \
    -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release \
    "-DCMAKE_INSTALL_RPATH=\$ORIGIN;\$ORIGIN/../../..;$VENV/lib" >"$BUILD.cmake.log" 2>&1 || {
    cat "$BUILD.cmake.log" >&2; exit 1; }
make -C "$BUILD" -j"$(nproc 2>/dev/null || echo 2)" install >"$BUILD.make.log" 2>&1 || {
    tail -n 60 "$BUILD.make.log" >&2; exit 1; }

# Make every process of the venv find the package (see dispatcher/ros/env.py for why a .pth).
SITE=$("$PY" -c 'import sysconfig; print(sysconfig.get_path("purelib"))')
PREFIX_SITE=$("$PY" -c 'import sys; v=sys.version_info; print(f"lib/python{v.major}.{v.minor}/site-packages")')
cp "$HERE/dispatcher/ros/env.py" "$PREFIX/$PREFIX_SITE/rulelang_msgs_env.py"
cat >"$SITE/_rulelang_msgs.pth" <<PTH
# Written by scripts/build_msgs.sh: finds rulelang_msgs in $PREFIX (see dispatcher/ros/env.py).
$PREFIX/$PREFIX_SITE
import importlib.util as _u; _u.find_spec("rulelang_msgs_env") and __import__("rulelang_msgs_env").activate("$PREFIX")
PTH

# Check the result from a clean environment the way every user of it will load it.
# (no PYTHONPATH/AMENT_PREFIX_PATH/LD_LIBRARY_PATH, nothing sourced: the .pth must suffice).
env -u PYTHONPATH -u AMENT_PREFIX_PATH -u LD_LIBRARY_PATH -u _ROS_WHEELS_BOOTSTRAP_COMPLETE \
    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "$PY" -c '
import rclpy
from rulelang_msgs.msg import RegulatoryElement, NetStatus
rclpy.init()
node = rclpy.create_node("rulelang_msgs_build_check")
node.create_publisher(NetStatus, "/rulelang_msgs_build_check", 1).publish(NetStatus(net="x"))
node.destroy_node()
rclpy.shutdown()' \
    || { echo "build_msgs.sh: built, but rulelang_msgs does not import" >&2; exit 1; }
echo "rulelang_msgs installed in $PREFIX"
