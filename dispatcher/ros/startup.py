"""What the dispatcher node checks at configure: the bundle, log, start nets, safe command."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

from dispatcher.deploy.bundle import LoadedBundle, Trust, load_for_dispatch
from dispatcher.deploy.loader import Bundle
from dispatcher.log.mcaplog import LogError, LogWriter
from dispatcher.log.protocol import T_SNAPSHOT, TOPIC_TYPES
from dispatcher.ros import params as ros_params
from dispatcher.ros.recorder import log_qos
from rulecore.errors import RulelangError


class StartupError(RulelangError):
    """The node cannot start (bad parameters, no nets); the text is for the user."""


def safe_command(bundle: Bundle, name: str, logger: Any) -> tuple[str, str, str] | None:
    """(command, topic, type) of the `safe_command` parameter; None for ''."""
    if not name:
        logger.warning("safe_command is empty: deactivation sends no command")
        return None
    binding = bundle.commands.get(name)
    if binding is None and name == ros_params.DEFAULT_SAFE_COMMAND:
        logger.warning(f"the bundle has no command {name!r}: deactivation sends no "
                          "command (set safe_command to one of its commands)")
        return None
    if binding is None:
        raise StartupError(f"safe_command {name!r} is not a command of the bundle (known: "
                           f"{', '.join(sorted(bundle.commands)) or 'none'})")
    return name, binding[0], binding[1]


def load_initial(trust: Trust | None, nets: str, params: str, logger: Any) -> LoadedBundle:
    loaded = load_for_dispatch(nets, params or None, trust=trust)
    if trust is not None and loaded.problems and not loaded.bundle.programs:
        raise StartupError(f"cannot load the nets from {nets!r}: "
                           + "; ".join(loaded.problems))
    for text in loaded.errors:
        logger.error(text)
    for d in loaded.bundle.diagnostics:
        if d.severity != "error":
            logger.warning(f"{d.location}: {d.message}")
    # A bad net file is reported and the others run (the loader's promise); a bundle
    # without nets, or parameters that do not fit, cannot run at all.
    if loaded.problems or not loaded.bundle.programs:
        raise StartupError("; ".join(loaded.problems)
                           or f"no net could be loaded from {nets!r}")
    return loaded


def open_log(value: str, commands: list[tuple[str, str, Any]]) -> LogWriter | None:
    """The log folder of the `log` parameter, its topic table written: the protocol's
    topics and `commands` (topic, type, declared QoS)."""
    if value == "none":
        return None
    path = Path(value) if value else Path("rulelang_logs") / (
        time.strftime("%Y%m%d-%H%M%S") + f"-{os.getpid()}")
    try:
        log = LogWriter(path)
        # Recorded with the QoS they are offered with (the snapshot is latched), so
        # `ros2 bag play` offers the same; commands with their binding's QoS.
        for topic, type_ in TOPIC_TYPES.items():
            log.add_topic(topic, type_, ("reliable", "transient_local", 1)
                          if topic == T_SNAPSHOT else None)
        for topic, type_, qos in commands:
            log.add_topic(topic, type_, log_qos(qos))
    except LogError as exc:
        raise StartupError(str(exc)) from None
    return log


def start_list(bundle: Bundle, names: list[str]) -> list[str]:
    unknown = [n for n in names if n not in bundle.programs]
    if unknown:
        raise StartupError(f"cannot start {', '.join(unknown)}: not in the bundle")
    return names
