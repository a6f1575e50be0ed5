"""The nets in other Petri-net tools: END is declared as the final marking in the ISO files
(rl:final-marking), and `rulelang export --format pm4py` gives PM4Py, a real process-mining
tool reading PNML, that final marking, the initial marking and the layout."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import pytest

from rulecore.pnml import parse_document, read_graphics, read_pnml, validate
from rulelang import cli
from rulelang.analysis.statespace import explore
from rulelang.tools.export import final_marking

REPO = Path(__file__).resolve().parent.parent
NETS = REPO / "generated_nets"
FILES = sorted(NETS.glob("*.pnml"))
P = "{http://www.pnml.org/version-2009/grammar/pnml}"


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("pm4py")
    assert cli.main(["export", str(NETS), "-o", str(out), "--format", "pm4py"]) == 0
    return out


def pm4py_read(path: Path) -> tuple[Any, dict[str, int], dict[str, int] | None, Any]:
    """PM4Py's reading of a PNML file, without guessing a final marking the file lacks:
    (net, initial marking, final marking or None, the net) by place id."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "imported without a specified final marking"
        import pm4py

        net, im, fm = pm4py.read_pnml(str(path), auto_guess_final_marking=False)
    by_id = {p.name: p for p in net.places}
    assert len(by_id) == len(net.places)
    return (by_id, {p.name: n for p, n in im.items()},
            None if fm is None else {p.name: n for p, n in fm.items()}, net)


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_end_is_the_final_marking_declared_in_every_iso_file_of_a_net_that_ends(
        path: Path) -> None:
    doc = parse_document(path.read_bytes())
    assert validate(doc) == []  # still ISO PNML
    (net_el,) = doc.getroot().findall(P + "net")
    (net,) = read_pnml(path.read_bytes())
    ends = [p.id for p in net.places if p.end]
    assert final_marking(net_el) == ([] if net.forever else ends)
    if not net.forever:
        # For the shipped nets (no parallel branches) the declaration is exact: every
        # reachable marking where the instance ends is END alone (docs/pnml-extension.md).
        space = explore(net)
        finished = [space.places_of(space.marking(s)) for s in range(space.num_states)
                    if space.is_end(s)]
        assert finished and all(m == ends for m in finished), finished


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_pm4py_reads_the_export_with_its_final_marking_initial_marking_and_layout(
        path: Path, exported: Path) -> None:
    (net,) = read_pnml(path.read_bytes())
    places, initial, final, pm_net = pm4py_read(exported / path.name)
    assert set(places) == {p.id for p in net.places}
    assert len(pm_net.transitions) == len(net.transitions)
    assert len(pm_net.arcs) == sum(len(t.inputs) + len(t.outputs) for t in net.transitions)
    assert initial == {p.id: 1 for p in net.places if p.initial}
    if net.forever:
        assert final is None  # declared none: PM4Py is not handed a made-up one
    else:
        assert final == {p.id: 1 for p in net.places if p.end}
    boxes = read_graphics(path.read_bytes())
    for pid, place in places.items():
        box = boxes[pid]
        assert place.properties["layout_information_petri"] == (
            (box.x, box.y), (box.width, box.height))


def test_without_the_export_pm4py_finds_no_final_marking_in_the_iso_file() -> None:
    """What the export adds: PM4Py does not read the rulelang vocabulary."""
    _, _, final, _ = pm4py_read(NETS / "stop.pnml")
    assert final is None


def test_the_export_is_pm4py_flavoured_not_iso(exported: Path) -> None:
    errors = validate(parse_document((exported / "stop.pnml").read_bytes()))
    assert errors and any("finalmarkings" in e for e in errors), errors


def test_export_compiles_rules_in_memory_and_refuses_a_bad_net_with_a_diagnostic(
        tmp_path: Path, exported: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "from-rules"
    assert cli.main(["export", str(REPO / "rules"), "-o", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {p.name for p in FILES}
    for f in FILES:  # the rules compile to the committed nets, layout included
        assert (out / f.name).read_bytes() == (exported / f.name).read_bytes(), f.name
    bad = tmp_path / "bad.pnml"
    bad.write_text("<pnml")
    assert cli.main(["export", str(bad), str(NETS / "stop.pnml"), "-o", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert f"{bad}:" in err and "error[unreadable-net]" in err and "Traceback" not in err
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["stop.pnml"]
