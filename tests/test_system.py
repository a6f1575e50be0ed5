"""The composed executive (rulelang.analysis.system): the shipped system's properties, planted
flaws found with counterexamples that span nets, counterexamples replayed as scenarios, and
the model checked against the real engine on every shipped scenario."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
import yaml

from dispatcher.deploy.loader import load_bundle
from dispatcher.sim.scenario import Simulation, load_scenario
from rulecore.netmodel import ImmediateTrigger, KillNet, Net, Place, RunNet, Transition
from rulelang.analysis.checker import check_whole_system, system_roots
from rulelang.analysis.scenarios import scenario_of
from rulelang.analysis.system import State, System, check_system
from rulelang.cli.main import main
from rulelang.compiler.compile import compile_paths
from rulelang.compiler.output import build_output, write_output

ROOT = Path(__file__).parent.parent
RULES = ROOT / "rules"


@pytest.fixture(scope="module")
def shipped() -> Any:
    return compile_paths([RULES])


def broken_rules(tmp_path: Path, old: str, new: str) -> Path:
    """A copy of the shipped rules with one edit in start.rl (and the interface beside it)."""
    rules = tmp_path / "rules"
    rules.mkdir()
    for p in RULES.glob("*.rl"):
        shutil.copy(p, rules / p.name)
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    start = rules / "start.rl"
    text = start.read_text()
    assert old in text, "start.rl changed shape; update this test"
    start.write_text(text.replace(old, new))
    return rules


def test_the_shipped_executive_proves_its_system_properties(shipped: Any) -> None:
    assert {p.name for p in shipped.interface.properties} >= {"stop_means_stop",
                                                              "manual_means_manual"}
    found, res = check_whole_system(shipped.nets, shipped.interface.properties)
    assert res is not None and res.complete and found == []
    assert res.states > len(shipped.nets)  # behaviours ran under the selector under start
    assert system_roots(shipped.nets) == ["start"]


def test_a_stop_button_that_leaves_the_selector_running_is_a_counterexample_across_nets(
        tmp_path: Path) -> None:
    rules = broken_rules(tmp_path, "on stop_button -> stopped { kill selector }",
                         "on stop_button -> stopped")
    result = compile_paths([rules])
    found, _ = check_whole_system(result.nets, result.interface.properties)
    by_name = {d.message.split("'")[1]: d for d in found}
    stop = by_name["stop_means_stop"]
    assert stop.severity == "error" and stop.span is not None
    assert stop.span.file.endswith("car.rl")
    assert stop.witness is not None
    assert {"start", "selector"} <= {w.split("/")[0] for w in stop.witness}
    # The selector goes on: it leaves a behaviour (ended, or killed on its deadline) and
    # `select` sends follow_path again.
    assert stop.witness[-1].startswith("selector/")
    assert "'selector' sends 'follow_path'" in stop.message
    assert any("message stop_button" in n for n in stop.notes)
    # Pressing start again runs a second selector beside the first.
    assert "one_run_at_a_time" in by_name


def test_a_run_without_a_deadline_is_found(shipped: Any) -> None:
    def no_deadline(n: Net) -> Net:
        if n.kind != "selector":
            return n
        return replace(n, transitions=tuple(replace(t, actions=tuple(
            replace(a, deadline=None) if isinstance(a, RunNet) else a for a in t.actions))
            for t in n.transitions))

    res = check_system([no_deadline(n) for n in shipped.nets], ["start"], [])
    (v, *_) = [v for v in res.violations if v.prop == "every_activation_ends_or_is_killed"]
    # Found as soon as a behaviour runs: nothing kills it at a deadline any more.
    assert v.witness()[-1].startswith("selector/activate_")
    assert res.pruned  # not explored past it


def test_a_state_property_in_the_interface_is_refused(tmp_path: Path) -> None:
    rules = broken_rules(tmp_path, "task start {", "task start {")
    car = rules / "car.rl"
    text = car.read_text().rstrip()
    car.write_text(text[:-1] + "  property nope: never wait and manual\n}\n")
    result = compile_paths([rules])
    assert "system-property-kind" in [d.code for d in result.diagnostics]


def test_a_counterexample_written_as_a_scenario_replays_to_the_same_violation(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rules = broken_rules(tmp_path, "on stop_button -> stopped { kill selector }",
                         "on stop_button -> stopped")
    nets, out = tmp_path / "nets", tmp_path / "cex"
    assert main(["compile", str(rules), "-o", str(nets)]) == 0
    assert main(["check", str(rules), "--scenarios", str(out)]) == 1
    text = capsys.readouterr().out
    assert "error[system-property-violated]" in text and "counterexample_stop_means_stop" in text
    scenario = out / "counterexample_stop_means_stop.yaml"
    assert main(["simulate", str(nets), str(scenario)]) == 1
    replay = capsys.readouterr().out
    assert "/local_nav/follow_path was published" in replay and "by selector" in replay
    # The same steps against the shipped (correct) nets pass: the scenario shows the flaw.
    assert main(["simulate", str(ROOT / "generated_nets"), str(scenario)]) == 0


def _late_kill(n: Net) -> Net:
    """A selector whose preemptions start the new behaviour first and kill the old one in a
    follow-up immediate firing: the preempting behaviour commands before the old `finally`."""
    if n.kind != "selector":
        return n
    places, ts = list(n.places), []
    for t in n.transitions:
        killed = [a for a in t.actions if isinstance(a, KillNet)]
        if not t.name.startswith("activate_") or not killed:
            ts.append(t)
            continue
        hand = f"{n.name}.p.handover_{t.name}"
        places.append(Place(hand, f"handover_{t.name}"))
        ts.append(replace(t, outputs=(*t.outputs, hand),
                          actions=tuple(a for a in t.actions if not isinstance(a, KillNet))))
        ts.append(Transition(f"{n.name}.t.hand_over_{t.name}", f"hand_over_{t.name}", (hand,),
                             (), ImmediateTrigger(), tuple(killed)))
    return replace(n, places=tuple(places), transitions=tuple(ts))


def test_the_shipped_preemptions_run_the_old_finally_before_the_new_behaviour_commands(
        shipped: Any) -> None:
    res = check_system(shipped.nets, ["start"], [])
    assert res.complete and not [v for v in res.violations
                                 if v.prop == "preempted_finally_first"]
    # ... and the property is not vacuous: the model does preempt overtaking.
    assert "killed/overtaking" in _model_labels(res)


def _model_labels(res: Any) -> set[str]:
    sysm = res.system
    seen: set[str] = set()
    first = sysm.initial()
    todo, done = [first.state], {first.state}
    while todo and len(done) < 5000:
        state = todo.pop()
        for ext in sysm.external(state):
            for o in sysm.step(state, ext):
                seen.update("/".join(lab) for lab in o.labels)
                if o.state not in done:
                    done.add(o.state)
                    todo.append(o.state)
    return seen


def test_a_preemption_that_kills_late_is_a_counterexample_that_replays_as_a_scenario(
        tmp_path: Path, shipped: Any, capsys: pytest.CaptureFixture[str]) -> None:
    planted = replace(shipped, nets=[_late_kill(n) for n in shipped.nets])
    res = check_system(planted.nets, ["start"], [])
    (v,) = [v for v in res.violations if v.prop == "preempted_finally_first"]
    assert v.behaviour == "overtaking" and v.other != "overtaking"
    assert "hand_over_" in v.witness()[-1] or any("hand_over_" in w for w in v.witness())
    doc, why = scenario_of(v, res)
    assert doc is not None, why
    nets, bad = tmp_path / "planted", tmp_path / "cex.yaml"
    write_output(build_output(planted), nets)
    bad.write_text(yaml.safe_dump(doc))
    assert main(["simulate", str(nets), str(bad)]) == 1
    replay = capsys.readouterr().out
    assert f"{v.other} commanded" in replay and "before overtaking ended" in replay
    # The same steps against the shipped nets pass: the scenario shows the flaw.
    assert main(["simulate", str(ROOT / "generated_nets"), str(bad)]) == 0


# --------------------------------------------------------------------------- model vs engine


def _model_view(state: State, sysm: System) -> list[tuple[Any, ...]]:
    out = []
    for net, parent, m, timers, _, _ in state:
        places = sysm.nets[net].net.places
        out.append((net, state[parent][0] if parent >= 0 else None,
                    tuple(sorted(p.name for i, p in enumerate(places) if m >> i & 1)),
                    tuple(sorted(t for t, _, _ in timers))))
    return sorted(out)


def _engine_view(engine: Any) -> list[tuple[Any, ...]]:
    insts = engine.instances()
    nets = {i["instance"]: i["net"] for i in insts}
    return sorted((i["net"], nets.get(i["parent"]), tuple(sorted(i["marking"])),
                   tuple(sorted(i["timers"]))) for i in insts)


class _Recorder:
    """The engine, with a view of its state after every host call the simulation makes."""

    def __init__(self, engine: Any) -> None:
        self.engine = engine
        self.calls: list[tuple[str, Any, list[tuple[Any, ...]]]] = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self.engine, name)

    def request_run(self, *a: Any, **kw: Any) -> Any:
        ticket = self.engine.request_run(*a, **kw)
        self.calls.append(("run", a[0], _engine_view(self.engine)))
        return ticket

    def on_message(self, topic: str, data: Any) -> None:
        self.engine.on_message(topic, data)
        self.calls.append(("message", topic, _engine_view(self.engine)))

    def advance(self, now: float | None = None) -> None:
        before = self.engine.stats["timer_expiries"]
        self.engine.advance(now)
        self.calls.append(("advance", self.engine.stats["timer_expiries"] - before,
                           _engine_view(self.engine)))


SCENARIOS = sorted((ROOT / "scenarios").glob("*.yaml"))


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_engine_step_on_a_shipped_scenario_is_a_step_of_the_model(
        shipped: Any, path: Path) -> None:
    bundle = load_bundle(ROOT / "generated_nets")
    sim = Simulation(bundle, load_scenario(path))
    rec = _Recorder(sim.engine)
    sim.engine = rec  # type: ignore[assignment]
    sim.run()
    sysm = System(shipped.nets, [])
    frontier: set[State] = {()}
    for i, (kind, arg, view) in enumerate(rec.calls):
        if kind == "run":  # the nets a scenario starts, at time 0, one after the other
            sysm.roots.append(arg)
            nxt = {sysm.initial().state}
        elif kind == "message":
            nxt = set(frontier)
            for s in frontier:
                for ext in sysm.external(s):
                    if ext[0] == "message" and ext[1] == arg:
                        nxt |= {o.state for o in sysm.step(s, ext)}
            nxt |= {o.state for s in nxt for ext in sysm.external(s) if ext[0] == "immediate"
                    for o in sysm.step(s, ext)}
        else:
            nxt = set(frontier)
            for _ in range(arg):
                nxt = {o.state for s in nxt for ext in sysm.external(s) if ext[0] == "timeout"
                       for o in sysm.step(s, ext)}
        matching = {s for s in nxt if _model_view(s, sysm) == view}
        assert matching, (f"call {i} ({kind} {arg}): the engine reached {view}, which the "
                          f"model does not: {[_model_view(s, sysm) for s in nxt][:4]}")
        frontier = matching
    assert len(rec.calls) > 3
