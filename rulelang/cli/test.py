"""`rulelang test [PATH...]`: play every scenario against the nets, in parallel, with a summary.

A PATH is a scenario file, a folder of scenarios (`*.yaml`), or a rules folder (one holding
`*.rl`): there the scenarios kept beside a behaviour's rule file (`crosswalk.rl` ->
`crosswalk.scenario.yaml`, `crosswalk.*.scenario.yaml`) are played. Without a PATH:
`scenarios/` and `rules/`. The nets are those of `--nets DIR`, else the rules folder compiled
afresh (what the rules say now, not a possibly stale generated folder). `--junit FILE` writes
a JUnit XML report for CI. Exit 0 when every scenario passes, 1 when one fails or cannot be
played or the rules do not compile, 2 on usage or I/O errors (a missing path, no scenario
found). The format and the runner: docs/scenarios.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rulecore.diagnostics import SourceCache, render, render_all
from rulelang.cli import errors
from rulelang.compiler.inputs import RULE_SUFFIX

SCENARIO_SUFFIX = ".yaml"
BESIDE_RULES = ".scenario.yaml"  # a behaviour's own scenarios, beside its rule file
DEFAULT_PATHS = (Path("scenarios"), Path("rules"))


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("test", help="play every scenario against the nets, in parallel",
                       description=(__doc__ or "").splitlines()[0])
    p.add_argument("paths", nargs="*", type=Path, metavar="PATH",
                   help="scenario files, folders of scenarios, or rules folders "
                        "(default: scenarios/ and rules/)")
    p.add_argument("--nets", type=Path, metavar="DIR",
                   help="compiled nets to play against (default: compile the rules folder)")
    p.add_argument("--rules", type=Path, metavar="DIR",
                   help="the rules folder to compile when --nets is not given (default: the "
                        "first rules folder among the paths, else rules/)")
    p.add_argument("--junit", type=Path, metavar="FILE", help="write a JUnit XML report here")
    p.add_argument("-j", "--jobs", type=int, default=0, metavar="N",
                   help="scenarios played at once (default: one per CPU; 1: in this process)")
    p.add_argument("--traces", type=Path, metavar="DIR",
                   help="write each scenario's JSON-lines trace here (docs/trace-format.md)")
    p.set_defaults(func=run)


@dataclass(frozen=True)
class Outcome:
    """What playing one scenario gave: passed, its failed expectations, or why it could not
    be played at all (`error`)."""

    path: str
    name: str
    seconds: float
    failures: tuple[str, ...] = ()
    error: str = ""

    @property
    def passed(self) -> bool:
        return not self.failures and not self.error


@dataclass
class Suite:
    outcomes: list[Outcome] = field(default_factory=list)
    seconds: float = 0.0

    @property
    def failed(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.failures and not o.error]

    @property
    def errors(self) -> list[Outcome]:
        return [o for o in self.outcomes if o.error]

    @property
    def passed(self) -> bool:
        return all(o.passed for o in self.outcomes)


# --------------------------------------------------------------------------- discovery


def is_rules_folder(path: Path) -> bool:
    return path.is_dir() and any(path.glob(f"*{RULE_SUFFIX}"))


def discover(paths: list[Path]) -> list[Path]:
    """The scenario files the paths name, each once, in a stable order."""
    found: list[Path] = []
    for p in paths:
        if p.is_file():
            found.append(p)
        elif is_rules_folder(p):
            found += sorted(p.glob(f"*{BESIDE_RULES}"))
        elif p.is_dir():
            found += sorted(p.glob(f"*{SCENARIO_SUFFIX}"))
    return list({f.resolve(): f for f in found}.values())


# --------------------------------------------------------------------------- playing

_BUNDLE: Any = None  # the bundle each worker process loads once (see _load)


def _load(nets_dir: str) -> None:
    from dispatcher.deploy.loader import load_bundle

    global _BUNDLE
    _BUNDLE = load_bundle(Path(nets_dir))


def _play(path: str, traces: str | None) -> Outcome:
    """One scenario against the worker's bundle (a module-level function: it is pickled to
    the worker processes)."""
    from dispatcher.engine.executive import ParamError
    from dispatcher.sim.scenario import ScenarioError, Simulation, load_scenario, trace_line

    started = time.perf_counter()
    name = Path(path).stem
    try:
        scenario = load_scenario(path)
        name = scenario.name
        result = Simulation(_BUNDLE, scenario).run()
    except (ScenarioError, ParamError) as exc:
        return Outcome(path, name, time.perf_counter() - started, error=str(exc))
    except Exception as exc:  # noqa: BLE001 - a crash is that scenario's error,
        # reported in the summary and the JUnit file; the rest of the suite still runs
        return Outcome(path, name, time.perf_counter() - started,
                       error=f"the simulation failed: {type(exc).__name__}: {exc}")
    if traces is not None:
        out = Path(traces) / f"{Path(path).name.removesuffix(SCENARIO_SUFFIX)}.jsonl"
        out.write_text("".join(trace_line(r) + "\n" for r in result.records),
                       encoding="utf-8")
    return Outcome(path, name, time.perf_counter() - started, tuple(result.failures))


def play_all(nets_dir: Path, scenarios: list[Path], jobs: int,
             traces: Path | None = None) -> Suite:
    """Every scenario, `jobs` at once in worker processes (the engine is pure Python, so
    threads would take turns on one core); jobs == 1 plays them in this process."""
    started = time.perf_counter()
    files = [str(s) for s in scenarios]
    trace_dir = None if traces is None else str(traces)
    if jobs == 1 or len(files) == 1:
        _load(str(nets_dir))
        outcomes = [_play(f, trace_dir) for f in files]
    else:
        with ProcessPoolExecutor(max_workers=jobs, initializer=_load,
                                 initargs=(str(nets_dir),)) as pool:
            outcomes = list(pool.map(_play, files, [trace_dir] * len(files)))
    return Suite(outcomes, time.perf_counter() - started)


# --------------------------------------------------------------------------- reports


def summary_text(suite: Suite) -> str:
    lines = []
    for o in suite.outcomes:
        verdict = "ok" if o.passed else ("ERROR" if o.error else "FAIL")
        lines.append(f"{verdict:<5} {o.name}  ({o.path}, {o.seconds:.2f} s)")
        lines += [f"      - {f}" for f in o.failures]
        if o.error:
            lines.append(f"      - not a usable scenario: {o.error}")
    passed = len(suite.outcomes) - len(suite.failed) - len(suite.errors)
    lines.append(f"{passed} passed, {len(suite.failed)} failed, {len(suite.errors)} "
                 f"could not be played, in {suite.seconds:.2f} s")
    return "\n".join(lines)


def build_junit(suite: Suite) -> bytes:
    """The JUnit XML report (the format CI systems read: one testcase per scenario, a
    <failure> per failed one, an <error> per unplayable one)."""
    from lxml import etree

    root = etree.Element("testsuites", name="rulelang test", tests=str(len(suite.outcomes)),
                         failures=str(len(suite.failed)), errors=str(len(suite.errors)),
                         time=f"{suite.seconds:.3f}")
    ts = etree.SubElement(root, "testsuite", name="scenarios", tests=str(len(suite.outcomes)),
                          failures=str(len(suite.failed)), errors=str(len(suite.errors)),
                          skipped="0", time=f"{suite.seconds:.3f}")
    for o in suite.outcomes:
        case = etree.SubElement(ts, "testcase", name=o.name,
                                classname=Path(o.path).parent.as_posix().replace("/", "."),
                                file=o.path, time=f"{o.seconds:.3f}")
        if o.error:
            etree.SubElement(case, "error", message=o.error, type="scenario-invalid")
        elif o.failures:
            fail = etree.SubElement(case, "failure", message=o.failures[0],
                                    type="expectation")
            fail.text = "\n".join(o.failures)
    data: bytes = etree.tostring(root, xml_declaration=True, encoding="UTF-8",
                                 pretty_print=True)
    return data


# --------------------------------------------------------------------------- the command


def _compiled(rules: Path, into: Path) -> bool:
    """Compile `rules` into `into`; False (diagnostics printed) when they do not compile."""
    from rulelang.compiler.compile import compile_paths
    from rulelang.compiler.layout import DiagramError
    from rulelang.compiler.output import build_output, write_output

    result = compile_paths([rules])
    if not result.ok:
        print(render_all(result.diagnostics, SourceCache(result.sources)), file=sys.stderr)
        return False
    try:
        write_output(build_output(result), into)
    except DiagramError as exc:
        print(f"rulelang test: error: the nets cannot be laid out: {exc}", file=sys.stderr)
        return False
    return True


def run(args: argparse.Namespace) -> int:
    paths = list(args.paths) or [p for p in DEFAULT_PATHS if p.exists()]
    if (code := errors.missing([*args.paths, args.nets, args.rules])) is not None:
        return code
    scenarios = discover(paths)
    if not scenarios:
        return errors.fail(args, "no scenarios found in " + ", ".join(map(str, paths)))
    jobs = args.jobs if args.jobs > 0 else (os.cpu_count() or 1)
    with tempfile.TemporaryDirectory(prefix="rulelang-test-") as tmp:
        nets = args.nets
        if nets is None:
            rules = args.rules or next((p for p in paths if is_rules_folder(p)), Path("rules"))
            if not is_rules_folder(rules):
                return errors.fail(args, f"no rules to compile in {rules}; give --nets DIR")
            nets = Path(tmp) / "nets"
            if not _compiled(rules, nets):
                return errors.INPUT_ERRORS
        from dispatcher.deploy.loader import load_bundle

        bundle = load_bundle(nets)
        for d in bundle.diagnostics:
            print(render(d), file=sys.stderr)
        if not bundle.programs:
            return errors.USAGE_OR_IO
        if args.traces is not None:
            args.traces.mkdir(parents=True, exist_ok=True)
        suite = play_all(nets, scenarios, jobs, args.traces)
    print(summary_text(suite))
    if args.junit is not None:
        try:
            args.junit.write_bytes(build_junit(suite))
        except OSError as exc:
            return errors.fail(args, f"cannot write {args.junit}: {exc.strerror}")
    return errors.OK if suite.passed and not bundle.errors else errors.INPUT_ERRORS
