"""Reload requests of the dispatcher node: read on a worker, swapped in or refused, answered."""

from __future__ import annotations

import concurrent.futures
import queue
from collections.abc import Callable
from typing import Any

from dispatcher.deploy.bundle import LoadedBundle, load_for_dispatch
from dispatcher.engine import records
from dispatcher.engine.executive import ParamError, ProgramError
from dispatcher.log.protocol import T_RELOAD_RESULT
from dispatcher.ros import requests
from dispatcher.ros.host import Host
from dispatcher.ros.reports import Reports

MAX_PENDING_RELOADS = 4  # reload requests waiting for the worker; more are refused at once


class Reloader:
    """Owns the reload worker and what it has read: requests are authorised on the executor
    thread, read and verified on the worker, applied on the executor thread again (woken by
    a guard condition); every request gets an answer."""

    def __init__(self, host: Host, reports: Reports,
                 adopt: Callable[[LoadedBundle], None]) -> None:
        self.host = host
        self.reports = reports
        self.adopt = adopt  # the node takes an accepted bundle for new runs
        self.pending = 0
        self._worker = concurrent.futures.ThreadPoolExecutor(
            max_workers=1, thread_name_prefix="rulelang-reload")
        self._done: queue.SimpleQueue[tuple[str, str, Any]] = queue.SimpleQueue()
        self._signal = host.node.create_guard_condition(self.apply_reloads)

    def on_reload(self, topic: str, fields: dict[str, Any]) -> None:
        """Authorise on the executor thread; read and verify on the worker; answer always."""
        host = self.host
        path = str(fields.get("path", "")) or self.param("nets")
        request_id = records.clip(str(fields.get("request_id", "")), records.MAX_NAME)
        if requests.authorise(host, "reload", topic, fields, "") is None:
            self.answer(request_id, [f"reload of {records.name_of(path)} refused: the "
                                     "request is not authorised (see /rulelang/dropped)"])
            return
        if self.pending >= MAX_PENDING_RELOADS:
            self.answer(request_id, [f"reload refused: {self.pending} reloads are being "
                                     "read already"])
            return
        self.pending += 1
        params, trust = self.param("params") or None, host.gate.trust

        def read() -> Any:
            return load_for_dispatch(path, params, trust=trust)

        def finished(future: concurrent.futures.Future[Any]) -> None:
            self._done.put((request_id, path, future))
            self._signal.trigger()

        self._worker.submit(read).add_done_callback(finished)

    def apply_reloads(self) -> None:
        """On the executor thread: swap in every bundle the worker has read."""
        self.host.tick()
        while True:
            try:
                request_id, path, future = self._done.get_nowait()
            except queue.Empty:
                return
            self.pending -= 1
            try:
                loaded: LoadedBundle = future.result()
                errors = [records.clip(e) for e in loaded.errors]
            except Exception as exc:  # noqa: BLE001 - every request gets an answer
                errors = [records.clip(f"cannot read the bundle: {exc!r}")]
            self.finish(request_id, path, loaded if not errors else None, errors)

    def finish(self, request_id: str, path: str, loaded: LoadedBundle | None,
               errors: list[str]) -> None:
        host = self.host
        previous = host.version
        if loaded is not None:
            try:
                host.step(lambda: host.engine.swap(loaded.bundle.programs.values(),
                                                   loaded.params))
            except (ProgramError, ParamError) as exc:
                errors = [records.clip(str(exc))]
        if errors or loaded is None:
            host.logger.error(f"reload of {records.name_of(path)} refused; bundle {previous} "
                              "stays active: " + records.clip("; ".join(errors)))
        else:
            self.adopt(loaded)
            host.logger.info(f"reloaded: bundle {host.version} from {loaded.directory} is "
                             "active for new runs")
            self.reports.changed()
        self.answer(request_id, errors, previous)
        self.reports.flush_snapshot()

    def answer(self, request_id: str, errors: list[str], previous: str | None = None) -> None:
        host = self.host
        self.reports.publish(T_RELOAD_RESULT, {
            "stamp": records.time_fields(host.seconds()), "request_id": request_id,
            "accepted": not errors, "bundle_version": host.version,
            "previous_version": previous or host.version, "errors": errors[:20]})

    def param(self, name: str) -> str:
        """A parameter as it is now (`nets` and `params` are the defaults of a reload)."""
        return str(self.host.node.get_parameter(name).value)

    def close(self) -> None:
        self._worker.shutdown(wait=False, cancel_futures=True)
