"""The dispatcher's control and report topics: names and message types, shared by the node,
its clients, the log and every reader of the log."""

from __future__ import annotations

T_RUN, T_KILL, T_RELOAD = "/rulelang/run", "/rulelang/kill", "/rulelang/reload"
T_STATUS, T_SNAPSHOT = "/rulelang/status", "/rulelang/snapshot"
T_RELOAD_RESULT, T_DROPPED, T_CONFIG = ("/rulelang/reload_result", "/rulelang/dropped",
                                        "/rulelang/config")
M = "rulelang_msgs/msg/"
TOPIC_TYPES = {T_RUN: M + "RunRequest", T_KILL: M + "KillRequest", T_RELOAD: M + "ReloadRequest",
               T_STATUS: M + "NetStatus", T_SNAPSHOT: M + "Snapshot",
               T_RELOAD_RESULT: M + "ReloadResult", T_DROPPED: M + "Dropped",
               T_CONFIG: "std_msgs/msg/String"}
# Every topic of the dispatcher's own (control plane and reports) starts with this.
INTERNAL_PREFIX = "/rulelang/"
