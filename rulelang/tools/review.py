"""The review site: a static HTML site (jinja2) of the nets, for reviewing a rule change.

An index with the hierarchy overview and one page per net: its diagram, the rule source with
line numbers (the diagram's places and transitions link to their lines), the bindings
(event, topic, type, guard; command, topic, fields), timers, parameters with defaults,
inputs and globals, declared properties, and the checker's findings and statistics. Pages
open from the file system: no server, no scripts from elsewhere, CSS inline.

`build_site` returns the data, `render_site` the HTML texts, `write_site` writes the folder.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jinja2

from rulecore import __version__
from rulecore.diagnostics import Diagnostic
from rulecore.exprtext import (
    action_text,
    expr_text,
    scalar_text,
    trigger_event_text,
    trigger_text,
)
from rulecore.netmodel import (
    Action,
    CancelTimer,
    LeadsTo,
    Marked,
    Net,
    Never,
    NeverSendAfter,
    Property,
    Publish,
    SourceRef,
    StartTimer,
    StateAnd,
    StateFormula,
    StateNot,
    TimeoutTrigger,
)
from rulelang.analysis import checker
from rulelang.compiler.layout import (
    file_stem,
    hierarchy_dot,
    hierarchy_edges,
    net_dot,
    timer_durations,
)
from rulelang.tools.diagram import inline_svg, render_dot

# =========================================================================== data


@dataclass
class Row:
    """One table row: cells as text, plus an optional source line to link to."""

    cells: list[str]
    line: int | None = None


@dataclass
class SourceLine:
    number: int
    text: str
    elements: list[str] = field(default_factory=list)  # places/transitions from this line


@dataclass
class CheckerResult:
    """What the checker said about one net; `available` False when it could not run."""

    available: bool
    note: str = ""
    findings: list[Diagnostic] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)


@dataclass
class NetPage:
    net: Net
    file: str
    svg: str
    activation: list[tuple[str, str]]
    events: list[Row]
    commands: list[Row]
    timers: list[Row]
    params: list[Row]
    variables: list[Row]
    properties: list[Row]
    source_file: str
    source: list[SourceLine] | None
    checker: CheckerResult
    calls: list[str]
    called_by: list[str]


@dataclass
class Site:
    pages: list[NetPage]
    hierarchy_svg: str
    start: list[str]
    checker_note: str
    general_findings: list[Diagnostic] = field(default_factory=list)
    version: str = __version__


# =========================================================================== the checker


def check_nets(nets: Sequence[Net]) -> tuple[dict[str, CheckerResult], list[Diagnostic]]:
    """Run the checker on the nets: per net its findings and statistics, plus the findings
    that belong to no net (e.g. a message package that is not installed). A checker failure
    is reported on the pages, never loses the site."""
    try:
        result = checker.check_nets(list(nets))
    except Exception as exc:  # noqa: BLE001 - the site is still useful without the checker
        note = f"the checker failed: {exc}"
        return {n.name: CheckerResult(False, note) for n in nets}, []
    out = {n.name: CheckerResult(True) for n in nets}
    general: list[Diagnostic] = []
    for d in result.diagnostics:
        if d.net in out:
            out[d.net].findings.append(d)
        else:
            general.append(d)
    for stats in result.stats:
        if stats.net in out:
            data = stats.to_json()
            data.pop("net", None)
            out[stats.net].stats = data
    return out, general


# =========================================================================== tables


def _src_line(src: SourceRef | None, file: str) -> int | None:
    return src.line if src is not None and src.file == file else None


def _where_used(net: Net, pred: Callable[[Action], bool]) -> list[str]:
    used: list[str] = []
    for p in net.places:
        if any(pred(a) for a in p.entry):
            used.append(f"entering {p.name}")
    for t in net.transitions:
        if any(pred(a) for a in t.actions):
            used.append(f"firing {t.name}")
    return used


def event_rows(net: Net) -> list[Row]:
    rows = []
    for e in net.events:
        guards = [f"{t.name}: {trigger_text(t.trigger)}" for t in net.transitions
                  if trigger_event_text(t.trigger) == e.name]
        if net.activation is not None and net.activation.trigger.event == e.name:
            guards.insert(0, f"activation: {trigger_text(net.activation.trigger)}")
        rows.append(Row([e.name, e.topic, e.type,
                         "" if e.where is None else expr_text(e.where),
                         "\n".join(guards), e.module], _src_line(e.source, net.source_file)))
    return rows


def command_rows(net: Net) -> list[Row]:
    rows = []
    for c in net.commands:
        sends = []
        for where, actions in _actions_by_element(net):
            for a in actions:
                if isinstance(a, Publish) and a.command == c.name:
                    sends.append(f"{where}: {action_text(a)}")
        rows.append(Row([c.name, c.topic, c.type, "\n".join(sends), c.module],
                        _src_line(c.source, net.source_file)))
    return rows


def _actions_by_element(net: Net) -> list[tuple[str, tuple[Action, ...]]]:
    return ([(f"entering {p.name}", p.entry) for p in net.places]
            + [(f"firing {t.name}", t.actions) for t in net.transitions])


def _starts(timer: str) -> Callable[[Action], bool]:
    return lambda a: isinstance(a, StartTimer) and a.timer == timer


def _cancels(timer: str) -> Callable[[Action], bool]:
    return lambda a: isinstance(a, CancelTimer) and a.timer == timer


def timer_rows(net: Net) -> list[Row]:
    durations = timer_durations(net)
    names = list(durations)
    names += [t.trigger.timer for t in net.transitions
              if isinstance(t.trigger, TimeoutTrigger) and t.trigger.timer not in names]
    rows = []
    for name in names:
        started = _where_used(net, _starts(name))
        cancelled = _where_used(net, _cancels(name))
        waits = [t.name for t in net.transitions
                 if isinstance(t.trigger, TimeoutTrigger) and t.trigger.timer == name]
        rows.append(Row([name, " | ".join(durations.get(name, ["never started"])),
                         ", ".join(started), ", ".join(cancelled), ", ".join(waits)]))
    return rows


def formula_text(f: StateFormula, names: dict[str, str]) -> str:
    if isinstance(f, Marked):
        return names.get(f.place, f.place)
    if isinstance(f, StateNot):
        return f"not {formula_text(f.operand, names)}"
    op = "and" if isinstance(f, StateAnd) else "or"
    return f"({formula_text(f.left, names)} {op} {formula_text(f.right, names)})"


def property_text(prop: Property, names: dict[str, str]) -> str:
    if isinstance(prop, Never):
        text = formula_text(prop.formula, names)
        return f"never {text[1:-1] if text.startswith('(') else text}"
    if isinstance(prop, NeverSendAfter):
        return (f"never send {prop.command} after {' or '.join(prop.after)} "
                f"until {' or '.join(prop.until)}")
    assert isinstance(prop, LeadsTo)
    after = names.get(prop.after, prop.after) if prop.after_kind == "place" else prop.after
    return (f"after {after} reach {names.get(prop.reach, prop.reach)} "
            f"before {names.get(prop.before, prop.before)}")


def _net_tables(net: Net) -> dict[str, list[Row]]:
    names = {p.id: p.name for p in net.places}
    return {
        "events": event_rows(net),
        "commands": command_rows(net),
        "timers": timer_rows(net),
        "params": [Row([p.name, p.type, scalar_text(p.default)],
                       _src_line(p.source, net.source_file)) for p in net.params],
        "variables": [Row([v.name, v.kind, v.message_type or v.type,
                           "" if v.initial is None else scalar_text(v.initial)],
                          _src_line(v.source, net.source_file)) for v in net.variables],
        "properties": [Row([p.name, property_text(p, names)],
                           _src_line(p.source, net.source_file)) for p in net.properties],
    }


def activation_rows(net: Net) -> list[tuple[str, str]]:
    act = net.activation
    if act is None:
        return []
    rows = [("when", trigger_text(act.trigger)), ("priority", str(act.priority)),
            ("deadline", expr_text(act.timeout) + " s (the selector kills it after this)")]
    if act.args:
        rows.append(("passes", ", ".join(f"{k} = {expr_text(v)}" for k, v in act.args)))
    return rows


# =========================================================================== sources


def read_source(file: str, roots: Sequence[Path],
                texts: dict[str, str] | None = None) -> list[str] | None:
    """The rule file's lines: from `texts` (what the compiler read), else looked up as given
    and under each root; None when absent."""
    if not file:
        return None
    if texts and file in texts:
        return texts[file].splitlines()
    candidates = [Path(file)] + [root / file for root in roots]
    candidates += [root / Path(file).name for root in roots]
    for path in candidates:
        try:
            return path.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError):
            continue
    return None


def source_lines(net: Net, lines: list[str] | None) -> list[SourceLine] | None:
    if lines is None:
        return None
    out = [SourceLine(i, text) for i, text in enumerate(lines, start=1)]
    elements: list[tuple[str, SourceRef | None]] = [(p.name, p.source) for p in net.places]
    elements += [(t.name, t.source) for t in net.transitions]
    for name, src in elements:
        if src is not None and src.file == net.source_file and 0 < src.line <= len(out):
            out[src.line - 1].elements.append(name)
    return out


# =========================================================================== building


def build_site(nets: Sequence[Net], *, start: Sequence[str] = (),
               source_roots: Sequence[Path] = (), sources: dict[str, str] | None = None,
               results: dict[str, CheckerResult] | None = None) -> Site:
    """Everything the pages show. Lays out every diagram (runs the Graphviz engine)."""
    general: list[Diagnostic] = []
    if results is None:
        results, general = check_nets(nets)
    known = [n.name for n in nets]
    edges = hierarchy_edges(nets)

    def page_link(name: str) -> str:
        return f"{file_stem(name)}.html"

    pages = []
    for net in nets:
        lines = read_source(net.source_file, source_roots, sources)

        def line_link(src: SourceRef, net: Net = net, has: bool = lines is not None) -> str:
            return f"#L{src.line}" if has and src.file == net.source_file else "#source"

        svg = inline_svg(render_dot(net_dot(net, link=page_link, known=known,
                                            source_link=line_link)))
        tables = _net_tables(net)
        pages.append(NetPage(
            net=net, file=page_link(net.name), svg=svg, activation=activation_rows(net),
            source_file=net.source_file, source=source_lines(net, lines),
            checker=results.get(net.name, CheckerResult(False, "not checked")),
            calls=[b for a, b in edges if a == net.name],
            called_by=[a for a, b in edges if b == net.name], **tables))
    hierarchy = inline_svg(render_dot(hierarchy_dot(nets, link=page_link, start=start)))
    notes = {r.note for r in results.values() if not r.available and r.note}
    return Site(pages, hierarchy, list(start), "; ".join(sorted(notes)), general)


def _env() -> jinja2.Environment:
    env = jinja2.Environment(loader=jinja2.PackageLoader("rulelang.tools", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True, keep_trailing_newline=True)
    env.filters["stem"] = file_stem
    return env


def render_site(site: Site) -> dict[str, str]:
    """File name -> HTML text."""
    env = _env()
    out = {"index.html": env.get_template("index.html").render(site=site)}
    page_t = env.get_template("net.html")
    for page in site.pages:
        out[page.file] = page_t.render(site=site, page=page)
    return out


def write_site(site: Site, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in render_site(site).items():
        path = out_dir / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written
