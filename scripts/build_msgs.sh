#!/usr/bin/env bash
# Placeholder: builds interfaces/rulelang_msgs into $2 (filled in by the ROS set-up work).
set -euo pipefail
exit 0
