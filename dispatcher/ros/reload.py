"""Reload requests of the dispatcher node: read on a worker, swapped in or refused, answered."""

from __future__ import annotations

import concurrent.futures
import queue
from typing import TYPE_CHECKING, Any

from dispatcher.deploy.bundle import LoadedBundle, load_for_dispatch
from dispatcher.engine import records
from dispatcher.engine.executive import ParamError, ProgramError
from dispatcher.log.protocol import T_RELOAD_RESULT
from dispatcher.ros import qos as ros_qos
from dispatcher.ros import reports, requests

if TYPE_CHECKING:
    from dispatcher.ros.node import Dispatcher

MAX_PENDING_RELOADS = 4  # reload requests waiting for the worker; more are refused at once


def on_reload(disp: Dispatcher, topic: str, fields: dict[str, Any]) -> None:
    """Authorise on the executor thread; read and verify on the worker; answer always."""
    path = str(fields.get("path", "")) or str(nets_param(disp))
    request_id = records.clip(str(fields.get("request_id", "")), records.MAX_NAME)
    if requests.authorise(disp, "reload", topic, fields, "") is None:
        answer_reload(disp, request_id, [f"reload of {records.name_of(path)} refused: "
                                         "the request is not authorised (see /rulelang/"
                                         "dropped)"])
        return
    if disp._reloads_pending >= MAX_PENDING_RELOADS:
        answer_reload(disp, request_id, [f"reload refused: {disp._reloads_pending} "
                                         "reloads are being read already"])
        return
    disp._reloads_pending += 1
    params, trust = params_param(disp) or None, disp.gate.trust

    def read() -> Any:
        return load_for_dispatch(path, params, trust=trust)

    def finished(future: concurrent.futures.Future[Any]) -> None:
        disp._reload_done.put((request_id, path, future))
        disp._reload_signal.trigger()

    disp._reload_worker.submit(read).add_done_callback(finished)


def apply_reloads(disp: Dispatcher) -> None:
    """On the executor thread: swap in every bundle the worker has read."""
    disp._tick()
    while True:
        try:
            request_id, path, future = disp._reload_done.get_nowait()
        except queue.Empty:
            return
        disp._reloads_pending -= 1
        try:
            loaded: LoadedBundle = future.result()
            errors = [records.clip(e) for e in loaded.errors]
        except Exception as exc:  # noqa: BLE001 - every request gets an answer
            errors = [records.clip(f"cannot read the bundle: {exc!r}")]
        finish_reload(disp, request_id, path, loaded if not errors else None, errors)


def finish_reload(disp: Dispatcher, request_id: str, path: str, loaded: LoadedBundle | None,
                   errors: list[str]) -> None:
    previous = disp.version
    if loaded is not None:
        try:
            disp._step(lambda: disp.engine.swap(loaded.bundle.programs.values(),
                                                loaded.params))
        except (ProgramError, ParamError) as exc:
            errors = [records.clip(str(exc))]
    if errors or loaded is None:
        disp.log_.error(f"reload of {records.name_of(path)} refused; bundle {previous} "
                        "stays active: " + records.clip("; ".join(errors)))
    else:
        disp.bundle, disp.version = loaded, loaded.version
        events_qos, commands_qos = ros_qos.binding_qos(
            p.net for p in loaded.bundle.programs.values())
        # New subscriptions follow the new bundle; endpoints that exist keep theirs.
        disp._event_qos.update(events_qos)
        disp._command_qos.update(commands_qos)
        disp._relative |= loaded.bundle.relative
        disp._make_command_publishers(loaded)
        disp._subscribe_bundle(loaded)
        disp._log_config()
        disp.log_.info(f"reloaded: bundle {disp.version} from {loaded.directory} is active "
                       "for new runs")
        disp._snapshot_due = True
    answer_reload(disp, request_id, errors, previous)
    if disp._snapshot_due:
        disp._snapshot_due = False
        reports.publish_snapshot(disp)


def answer_reload(disp: Dispatcher, request_id: str, errors: list[str],
                   previous: str | None = None) -> None:
    result = {"stamp": records.time_fields(disp._t_ns / 1e9), "request_id": request_id,
              "accepted": not errors, "bundle_version": disp.version,
              "previous_version": previous or disp.version, "errors": errors[:20]}
    disp._publish_own(T_RELOAD_RESULT, result)


def nets_param(disp: Dispatcher) -> str:
    return str(disp.node.get_parameter("nets").value)


def params_param(disp: Dispatcher) -> str:
    return str(disp.node.get_parameter("params").value)
