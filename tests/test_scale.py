"""A rulebook of hundreds of behaviours: a command line that answers at once, nets every tool
opens at any size, a benchmark rulebook that is healthy. (Times are measured in
benchmarks/bench_scale.py; these tests assert what makes them small.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from dispatcher.deploy.loader import load_bundle
from rulecore import pnml
from rulecore.diagnostics import Diagnostic
from rulecore.manifest import read_manifest
from rulecore.netmodel import ImmediateTrigger, Net, Place, Transition
from rulecore.pnml import read_graphics, read_pnml
from rulecore.pnml_write import render_pnml
from rulelang.cli.check import load as check_load
from rulelang.cli.main import COMMANDS
from rulelang.compiler import layout
from rulelang.compiler.compile import compile_paths
from rulelang.compiler.output import build_output, write_output

# What only `rulelang check` (and the tools built on the checker) may pay for.
HEAVY = ("z3", "numpy", "networkx")
ROOT = Path(__file__).resolve().parent.parent


def _modules_after(argv: list[str]) -> list[str]:
    """The heavy packages a fresh interpreter holds after running `rulelang ARGV`."""
    code = (f"import sys\nfrom rulelang.cli.main import main\n"
            f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
            f"print('\\n' + __import__('json').dumps(sorted({{m.split('.')[0] for m in "
            f"sys.modules}} & {set(HEAVY)!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    return list(json.loads(out.stdout.strip().splitlines()[-1]))


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["compile", "--help"],
                                  ["check", "--help"]], ids=" ".join)
def test_help_and_version_import_no_solver_no_numpy_no_networkx(argv: list[str]) -> None:
    assert _modules_after(argv) == []


def test_every_commands_help_imports_none_of_them() -> None:
    # One interpreter per command would take a while; importing every command's module
    # (what `rulelang --help` does) in one is the same question.
    code = ("import importlib, json, sys\n"
            f"for m in {sorted(COMMANDS.values())!r}:\n    importlib.import_module(m)\n"
            f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & "
            f"{set(HEAVY)!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120)
    assert json.loads(out.stdout) == []


def test_check_still_loads_the_checker_when_it_runs() -> None:
    # The lazy imports must not make check skip its analyses: a run of check imports them.
    assert set(_modules_after(["check", str(ROOT / "rules" / "stop.rl"), "--format", "json"])) == set(HEAVY)


# --------------------------------------------------------------------------- nets of any size


def _star(branches: int, kind: str = "plain") -> Net:
    """A selector-like net: one place choosing among `branches` branches and back."""
    places = [Place("hub", "select", initial=True)]
    places += [Place(f"b{i}", f"b{i}") for i in range(branches)]
    ts = []
    for i in range(branches):
        ts.append(Transition(f"a{i}", f"a{i}", ("hub",), (f"b{i}",), ImmediateTrigger()))
        ts.append(Transition(f"e{i}", f"e{i}", (f"b{i}",), ("hub",), ImmediateTrigger()))
    return Net("star", kind, tuple(places), tuple(ts), forever=True)  # type: ignore[arg-type]


def _chain(length: int) -> Net:
    """A task of `length` immediate steps to END: big, and what every reader must accept."""
    places = [Place(f"p{i}", f"p{i}", initial=i == 0, end=i == length) for i in range(length + 1)]
    ts = [Transition(f"t{i}", f"t{i}", (f"p{i}",), (f"p{i + 1}",), ImmediateTrigger())
          for i in range(length)]
    return Net("chain", "task", tuple(places), tuple(ts))


def test_a_net_too_big_for_the_layout_engine_is_laid_out_without_it(
        monkeypatch: pytest.MonkeyPatch) -> None:
    def no_engine(dot: str, fmt: str) -> bytes:
        raise AssertionError("the layout engine was run for a net over ENGINE_MAX_NODES")

    monkeypatch.setattr(layout, "run_engine", no_engine)
    net = _star(layout.ENGINE_MAX_NODES)
    boxes = layout.positions([net])["star"]
    assert set(boxes) == {p.id for p in net.places} | {t.id for t in net.transitions}
    assert len({(b.x, b.y) for b in boxes.values()}) == len(boxes), "two nodes on one spot"
    assert read_graphics(render_pnml(net, boxes)) == boxes  # what a PNML editor opens


def test_a_net_within_the_engines_size_is_still_laid_out_by_it(
        monkeypatch: pytest.MonkeyPatch) -> None:
    ran: list[str] = []
    real = layout.run_engine

    def counted(dot: str, fmt: str) -> bytes:
        ran.append(fmt)
        return real(dot, fmt)

    monkeypatch.setattr(layout, "run_engine", counted)
    small, big = _star(5), _chain(layout.ENGINE_MAX_NODES)
    laid = layout.positions([small, big])
    assert ran == ["json"] and set(laid) == {"star", "chain"}
    assert laid["star"] != layout.layered_boxes(small)


def test_the_grammar_check_of_a_big_page_finds_what_the_whole_check_finds() -> None:
    # Validated in chunks (linear time); a duplicate id and an arc to nowhere across chunks
    # are still found, and a bad attribute in the middle of the page too.
    net = _star(pnml.VALIDATE_CHUNK)
    doc = pnml.parse_document(render_pnml(net))
    assert pnml.validate(doc) == []
    nodes = list(doc.getroot().iter(f"{{{pnml.PNML_NS}}}transition"))
    nodes[-1].set("id", nodes[0].get("id", ""))
    assert any("used twice" in e for e in pnml.validate(doc))
    nodes[-1].set("id", f"e{pnml.VALIDATE_CHUNK - 1}")
    assert pnml.validate(doc) == []
    nodes[len(nodes) // 2].set("bogus", "1")
    assert any("bogus" in e for e in pnml.validate(doc))
    assert read_pnml(render_pnml(net))[0] == net  # read back as it was written


@pytest.fixture(scope="module")
def big_bundle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped rules compiled with a task too big for the default reader limits."""
    result = compile_paths([ROOT / "rules"])
    assert result.ok
    result.nets.append(_chain(14_000))
    out = tmp_path_factory.mktemp("bundle") / "nets"
    write_output(build_output(result), out)
    return out


def test_a_bundle_over_the_default_limits_declares_the_ones_it_needs(big_bundle: Path) -> None:
    data = (big_bundle / "chain.pnml").read_bytes()
    with pytest.raises(pnml.PnmlError) as refused:
        read_pnml(data)  # the defaults refuse it: the limits are real
    assert refused.value.code == "pnml-too-large"
    limits = read_manifest(big_bundle).limits
    assert limits.max_bytes >= len(data) > pnml.MAX_BYTES
    assert read_pnml(data, limits=limits)[0].name == "chain"


def test_check_deploy_and_the_dispatcher_read_what_the_compiler_wrote(
        big_bundle: Path, tmp_path: Path) -> None:
    loaded = check_load([big_bundle])  # what `rulelang check DIR` reads
    assert [d.code for d in loaded.diagnostics] == []
    assert "chain" in {n.name for n in loaded.nets}
    bundle = load_bundle(big_bundle)  # what the dispatcher (and deploy's check) load
    assert [d.code for d in bundle.diagnostics] == [] and "chain" in bundle.programs


def test_a_manifest_cannot_raise_the_limits_past_the_ceilings(tmp_path: Path) -> None:
    for bad in ({"max_bytes": pnml.CEILING_BYTES + 1}, {"max_elements": 0},
                {"max_bytes": "big"}, {"other": 1}, [1]):
        with pytest.raises(ValueError):
            pnml.ReadLimits.from_json(bad)
    assert pnml.ReadLimits.from_json(None) == pnml.DEFAULT_LIMITS


# --------------------------------------------------------------------------- the benchmark rulebook


def _bench_scale() -> Any:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    try:
        import bench_scale
    finally:
        sys.path.remove(str(ROOT / "benchmarks"))
    return bench_scale


def _findings(rules: Path) -> list[Diagnostic]:
    from rulelang.analysis.checker import check_nets, check_whole_system

    result = compile_paths([rules])
    assert result.ok, [d.message for d in result.diagnostics]
    found, _ = check_whole_system(result.nets, result.interface.properties)
    return [d for d in check_nets(result.nets).diagnostics + found if d.severity != "note"]


def test_the_generated_rulebook_checks_clean(tmp_path: Path) -> None:
    # Every activation reachable and disjoint from the others (a kind of its own, or a band
    # of the front car's speed inside the parameter ranges): no error, no warning.
    bench = _bench_scale()
    assert bench.write_rule_set(tmp_path / "rules", 16) == 16
    assert [(d.code, d.message) for d in _findings(tmp_path / "rules")] == []


def test_the_checker_finds_every_defect_planted_in_the_generated_rulebook(
        tmp_path: Path) -> None:
    bench = _bench_scale()
    planted = bench.write_defective_set(tmp_path / "rules", 16)
    found = _findings(tmp_path / "rules")
    for stem, code in planted.items():
        at = [d for d in found if d.code == code and d.span is not None
              and Path(d.span.file).stem == stem]
        assert at, f"{code} in {stem}.rl not found: {[(d.code, d.span) for d in found]}"
    # and nothing but what the defects cause: every finding names a defect's behaviour
    assert all(any(stem in d.message for stem in planted) for d in found), \
        [d.message for d in found]
