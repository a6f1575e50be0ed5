"""Benchmark of the language server: completion latency on the shipped rules, over stdio.

Spawns `rulelang lsp`, opens every shipped rule file as an editor would (its diagnostics
awaited), then asks for completions where an author types them — a field after `element.`,
a command after `send `, a state after `-> `, an event after `on `, anywhere else — and
times each request's round trip over JSON-RPC. The baseline, measured in the same run, is
the round trip of a request that does no work (a hover on a blank line): what the protocol
and the pipes cost. Prints one JSON object: per kind and overall the median, p95 and max in
ms, the baseline, and whether the p95 of every completion is within the goal (50 ms).

    .venv/bin/python benchmarks/bench_lsp.py --rounds 20
"""

from __future__ import annotations

import argparse
import asyncio
import json
import platform
import shutil
import statistics
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from lsprotocol import types as lsp
from pygls.lsp.client import LanguageClient

GOAL_MS = 50.0
# (kind, text inserted on a new line after the first `state ... {`, the column asked at)
TYPED = [("field", "    on element."), ("command", "    entry { send "),
         ("state", "    on element_passed -> "), ("event", "    on "), ("anything", "    ")]


def _ms(samples: list[float]) -> dict[str, float]:
    ordered = sorted(samples)
    return {"median_ms": round(statistics.median(ordered) * 1000, 3),
            "p95_ms": round(ordered[min(len(ordered) - 1, int(0.95 * len(ordered)))] * 1000, 3),
            "max_ms": round(ordered[-1] * 1000, 3), "requests": len(ordered)}


async def _run(rounds: int) -> dict[str, Any]:
    client = LanguageClient("bench", "1")
    arrived: dict[str, asyncio.Event] = {}

    @client.feature(lsp.TEXT_DOCUMENT_PUBLISH_DIAGNOSTICS)
    def published(params: lsp.PublishDiagnosticsParams) -> None:
        arrived.setdefault(params.uri, asyncio.Event()).set()

    exe = shutil.which("rulelang") or str(ROOT / ".venv" / "bin" / "rulelang")
    await client.start_io(exe, "lsp", cwd=str(ROOT))
    await client.initialize_async(lsp.InitializeParams(capabilities=lsp.ClientCapabilities(),
                                                       root_uri=ROOT.as_uri()))
    client.initialized(lsp.InitializedParams())
    samples: dict[str, list[float]] = {k: [] for k, _, in TYPED}
    baseline: list[float] = []
    files = sorted((ROOT / "rules").glob("*.rl"))
    for path in files:
        uri = path.resolve().as_uri()
        text = path.read_text()
        arrived[uri] = asyncio.Event()
        client.text_document_did_open(lsp.DidOpenTextDocumentParams(
            lsp.TextDocumentItem(uri, "rulelang", 1, text)))
        await asyncio.wait_for(arrived[uri].wait(), 120)
        lines = text.splitlines()
        at = next((i for i, line in enumerate(lines) if line.strip().startswith(
            ("state ", "initial state ")) and line.rstrip().endswith("{")), None)
        if at is None:  # the interface: only the baseline
            at = 0
        version = 1
        for kind, typed in TYPED:
            version += 1
            edited = "\n".join([*lines[:at + 1], typed, *lines[at + 1:]]) + "\n"
            client.text_document_did_change(lsp.DidChangeTextDocumentParams(
                lsp.VersionedTextDocumentIdentifier(version, uri),
                [lsp.TextDocumentContentChangeWholeDocument(edited)]))
            for _ in range(rounds):
                started = time.perf_counter()
                await client.text_document_completion_async(lsp.CompletionParams(
                    lsp.TextDocumentIdentifier(uri), lsp.Position(at + 1, len(typed))))
                samples[kind].append(time.perf_counter() - started)
                started = time.perf_counter()
                await client.text_document_hover_async(lsp.HoverParams(
                    lsp.TextDocumentIdentifier(uri), lsp.Position(at + 1, 0)))
                baseline.append(time.perf_counter() - started)
    await client.shutdown_async(None)
    client.exit(None)
    await client.stop()
    every = [s for v in samples.values() for s in v]
    overall = _ms(every)
    return {"benchmark": "lsp-completion", "python": platform.python_version(),
            "files": len(files), "rounds": rounds,
            "completion": overall, "by_kind": {k: _ms(v) for k, v in samples.items()},
            "baseline_empty_request": _ms(baseline),
            "goal_ms": GOAL_MS, "goal_met": overall["p95_ms"] <= GOAL_MS}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20,
                        help="completions asked per file and kind")
    args = parser.parse_args()
    print(json.dumps(asyncio.run(_run(args.rounds)), indent=2))


if __name__ == "__main__":
    main()
