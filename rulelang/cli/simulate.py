"""`rulelang simulate NETS_DIR SCENARIO.yaml`: play a scenario against the nets on virtual time.

Output is a readable timeline (default) or the JSON-lines trace of docs/trace-format.md
(`--format jsonl`). Exit 0 when every expectation holds, 1 when one fails or a net file was
rejected, 2 for a scenario or parameter file that cannot be used.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import IO, Any

from rulelang.cli import errors


def register(sub: Any) -> None:
    p = sub.add_parser("simulate", help="run nets against a scenario on virtual time",
                       description=__doc__.splitlines()[0])
    p.add_argument("nets_dir", type=Path, help="compiled nets (manifest.json + *.pnml)")
    p.add_argument("scenario", type=Path, help="scenario YAML file")
    p.add_argument("--format", choices=("text", "jsonl"), default="text")
    p.add_argument("--params", type=Path, help="deployment YAML {net: {param: value}}; the "
                   "scenario's own params override it")
    p.add_argument("-o", "--output", type=Path, help="write the timeline/trace here")
    p.add_argument("--quiet", action="store_true", help="print only the verdict (with -o the "
                   "file still gets the whole timeline/trace)")
    p.set_defaults(func=run)


def _params(path: Path | None) -> dict[str, dict[str, Any]]:
    import yaml

    from dispatcher.engine.executive import ParamError

    if path is None:
        return {}
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8")) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ParamError(f"{path}: {exc}") from None
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise ParamError(f"{path}: expected a mapping {{net: {{param: value}}}}")
    return doc


def _brief(data: Any) -> str:
    text = json.dumps(data, separators=(", ", ": "), sort_keys=True)
    return text if len(text) <= 90 else text[:87] + "..."


def format_record(rec: dict[str, Any]) -> str | None:
    """One timeline line for a trace record (None: not shown in the timeline)."""
    t = f"{rec['t']:9.3f}"
    kind = rec["kind"]
    if kind == "message":
        heard = "" if rec["heard"] else "  (not listened to)"
        origin = "  (reaction)" if rec.get("origin") == "reaction" else ""
        return f"{t}  msg   {rec['topic']} {_brief(rec['data'])}{origin}{heard}"
    if kind == "fire":
        trig = rec.get("trigger") or {}
        why = trig.get("event") or trig.get("timer") or trig.get("net") or trig.get("kind")
        return (f"{t}  fire  {rec['net']}#{rec['instance']} {rec['transition']} ({why})"
                f" -> {', '.join(rec['marking'])}")
    if kind == "command":
        return f"{t}  cmd   {rec['command']} {rec['topic']} {_brief(rec['data'])}"
    if kind == "dropped":
        return f"{t}  drop  {rec['topic']}: {rec['reason']}"
    if kind == "status":
        who = rec["net"] + (f"#{rec['instance']}" if rec.get("instance") else "")
        extra = f": {rec['detail']}" if rec.get("detail") else ""
        mark = f"  [{', '.join(rec['marking'])}]" if rec["status"] == "started" else ""
        return f"{t}  {rec['status']:<5} {who}{mark}{extra}"
    if kind == "expect" and not rec["ok"]:
        return f"{t}  FAIL  {rec['detail']}"
    if kind == "scenario":
        return (f"scenario {rec['name']!r}: nets {', '.join(rec['start'])} from "
                f"{rec['nets_dir']}, until {rec['until']:g} s")
    return None


def run(args: argparse.Namespace) -> int:
    # Imported here, not at the top: `rulelang --help` imports every command's module.
    from dispatcher.deploy.loader import load_bundle
    from dispatcher.engine.executive import ParamError
    from dispatcher.sim.scenario import ScenarioError, Simulation, load_scenario, trace_line
    from rulecore.diagnostics import render
    from rulecore.messages import make

    if (code := errors.missing([args.nets_dir, args.scenario, args.params])) is not None:
        return code
    bundle = load_bundle(args.nets_dir)
    for d in bundle.diagnostics:
        print(render(d), file=sys.stderr)
    if not bundle.programs:
        return 2
    try:
        scenario = load_scenario(args.scenario)
        sim = Simulation(bundle, scenario, params=_params(args.params))
    except ScenarioError as exc:
        print(render(make("scenario-invalid", file=str(args.scenario), reason=str(exc))),
              file=sys.stderr)
        return 2
    except ParamError as exc:
        return errors.fail(args, f"parameters: {exc}")
    result = sim.run()
    out: IO[str] = sys.stdout
    opened = None
    if args.output is not None:
        try:
            opened = out = args.output.open("w", encoding="utf-8")
        except OSError as exc:
            return errors.fail(args, f"cannot write {args.output}: {exc.strerror}")
    try:
        # --quiet keeps the terminal to the verdict; a file given with -o always gets the
        # whole trace (it was written empty).
        if not args.quiet or opened is not None:
            for rec in result.records:
                line = trace_line(rec) if args.format == "jsonl" else format_record(rec)
                if line is not None:
                    print(line, file=out)
    finally:
        if opened is not None:
            opened.close()
    verdict = "passed" if result.passed else f"FAILED ({len(result.failures)})"
    summary = [f"{scenario.name}: {verdict}"] + [f"  - {f}" for f in result.failures]
    print("\n".join(summary), file=sys.stderr if args.format == "jsonl" and not args.output
          else sys.stdout)
    return 0 if result.passed and not bundle.errors else 1
