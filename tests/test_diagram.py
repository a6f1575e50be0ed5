"""Diagrams: nets to DOT to SVG/PNG, readable expression text, the `diagram` command."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from lxml import etree
from review_nets import all_nets, crosswalk_net

from rulecore.exprtext import action_text, expr_text, trigger_text
from rulecore.netmodel import (
    Binary,
    Call,
    Const,
    MessageTrigger,
    Net,
    Place,
    Publish,
    Ref,
    RunNet,
    StartTimer,
    TimeoutTrigger,
    Transition,
    Unary,
)
from rulecore.pnml import Box, read_graphics, read_pnml
from rulecore.pnml_write import render_pnml
from rulelang import cli
from rulelang.compiler import layout
from rulelang.tools import diagram

REPO = Path(__file__).resolve().parent.parent
SVG = "{http://www.w3.org/2000/svg}"


def _texts(root: etree._Element) -> str:
    return "\n".join("".join(t.itertext()) for t in root.iter(SVG + "text"))


@pytest.fixture(scope="module")
def nets() -> list[Net]:
    # Through PNML and back: diagrams are drawn from what a deployment holds.
    return [read_pnml(render_pnml(n))[0] for n in all_nets()]


@pytest.fixture(scope="module")
def rendered(nets: list[Net], tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("diagrams")
    diagram.write_diagrams(nets, out, ("svg", "png"), start=["start"])
    return out


# --------------------------------------------------------------------------- expression text


def test_expressions_read_like_guards_with_only_the_needed_parentheses() -> None:
    a, b, c = Ref("event", "e", ("a",)), Ref("param", "b"), Ref("global", "c")
    assert expr_text(Binary("and", Binary("<", a, Const(30.0)),
                            Binary("==", Ref("event", "e", ("kind",)), Const("stop")))) \
        == 'e.a < 30.0 and e.kind == "stop"'
    assert expr_text(Binary("*", Binary("+", a, b), c)) == "(e.a + b) * c"
    assert expr_text(Binary("-", a, Binary("-", b, c))) == "e.a - (b - c)"
    assert expr_text(Binary("-", Binary("-", a, b), c)) == "e.a - b - c"
    assert expr_text(Unary("not", Binary("or", a, b))) == "not (e.a or b)"
    assert expr_text(Binary("and", Unary("not", a), b)) == "not e.a and b"
    assert expr_text(Unary("-", Binary("+", a, b))) == "-(e.a + b)"
    assert expr_text(Call("distance", (Ref("event", "pose"), Ref("input", "element",
                                                                 ("position",))))) \
        == "distance(pose, element.position)"
    assert expr_text(Const(True)) == "true"
    assert expr_text(Const('say "hi"')) == '"say \\"hi\\""'


def test_actions_and_triggers_read_as_one_line_each() -> None:
    assert action_text(Publish("follow_path", "/t", "std_msgs/msg/Float64",
                               ((("data",), Const(9.0)),))) == "follow_path(data=9.0)"
    assert action_text(StartTimer("ini", Const(0.3))) == "start timer ini (0.3 s)"
    assert action_text(RunNet("stop", (("element", Ref("event", "next_element")),),
                              mode="serial")) == "run stop(element=next_element) (serial)"
    assert trigger_text(MessageTrigger("next_element", Binary(
        "<", Ref("event", "next_element", ("distance",)), Const(30.0))))  \
        == "next_element [next_element.distance < 30.0]"
    assert trigger_text(TimeoutTrigger("confirm")) == "timeout confirm"


# --------------------------------------------------------------------------- SVG content


@pytest.mark.parametrize("name", ["start", "selector", "crosswalk"])
def test_every_place_and_transition_of_the_net_is_in_its_svg(
        nets: list[Net], rendered: Path, name: str) -> None:
    net = next(n for n in nets if n.name == name)
    svg = (rendered / f"{name}.svg").read_bytes()
    ids = diagram.svg_ids(svg)  # parses as XML or raises
    assert ids["place"] == {p.id for p in net.places}
    assert ids["transition"] == {t.id for t in net.transitions}
    text = _texts(diagram.parse_svg(svg))
    for p in net.places:
        assert p.name in text


def test_the_initial_marking_is_drawn_as_a_visible_token(nets: list[Net], rendered: Path) -> None:
    root = diagram.parse_svg((rendered / "crosswalk.svg").read_bytes())
    groups = {g.get("id"): g for g in root.iter(SVG + "g")}
    ini = groups["crosswalk.p.ini"]
    assert "marked" in ini.get("class", "").split()
    assert ini.find(f"{SVG}circle[@class='token']") is not None
    watch = groups["crosswalk.p.watch"]
    assert "marked" not in watch.get("class", "").split()
    # END is a double circle: two ellipses.
    assert len(list(groups["crosswalk.p.END"].iter(SVG + "ellipse"))) == 2


def test_transitions_show_event_guard_and_timer_duration(rendered: Path) -> None:
    text = _texts(diagram.parse_svg((rendered / "crosswalk.svg").read_bytes()))
    assert "timeout ini (0.3 s)" in text
    assert "timeout confirm (confirm_timeout s)" in text
    assert "element_passed [element_passed.id == element.id" in text
    assert "pedestrian, priority 1" in text
    # place entry actions as annotations
    assert 'watch(kind="pedestrian", enable=true)' in text
    assert "follow_path(data=slow_speed)" in text


def test_sub_net_runs_link_to_the_called_nets_diagram(rendered: Path) -> None:
    root = diagram.parse_svg((rendered / "start.svg").read_bytes())
    links = [a.get("{http://www.w3.org/1999/xlink}href") for a in root.iter(SVG + "a")]
    assert "selector.svg" in links
    sel = diagram.parse_svg((rendered / "selector.svg").read_bytes())
    assert "crosswalk.svg" in [a.get("{http://www.w3.org/1999/xlink}href")
                               for a in sel.iter(SVG + "a")]


def test_the_hierarchy_overview_shows_which_net_starts_which(rendered: Path) -> None:
    root = diagram.parse_svg((rendered / "hierarchy.svg").read_bytes())
    ids = {g.get("id") for g in root.iter(SVG + "g")}
    assert {"run.start.selector", "run.selector.crosswalk"} <= ids
    assert {"net.start", "net.selector", "net.crosswalk"} <= ids


def test_png_is_written_on_request(rendered: Path) -> None:
    for name in ("start", "selector", "crosswalk", "hierarchy"):
        assert (rendered / f"{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hostile_names_are_escaped_into_valid_svg() -> None:
    evil = 'we"ird\\ <b>&amp; \n\x01name'
    p0 = Place("x.p.a", evil, initial=True, entry=(Publish(evil, "/t", "std_msgs/msg/String",
                                                           ((("data",), Const(evil)),)),))
    p1 = Place('x.p."b"', "b}; digraph {", end=True)
    t = Transition("x.t.<t>", evil, (p0.id,), (p1.id,), MessageTrigger(evil, Binary(
        "==", Ref("event", evil, ("data",)), Const(evil))))
    net = Net("x", "plain", (p0, p1), (t,))
    svg = diagram.render_dot(diagram.net_dot(net))
    ids = diagram.svg_ids(svg)
    assert ids["place"] == {p0.id, p1.id}
    assert ids["transition"] == {t.id}
    assert 'we"ird\\ <b>&amp;' in _texts(diagram.parse_svg(svg))


def test_a_hostile_net_name_cannot_escape_the_output_folder() -> None:
    assert diagram.file_stem("../../etc/passwd") == "_.._etc_passwd"
    assert "/" not in diagram.file_stem("a/b")


# --------------------------------------------------------------------------- the command


def _pnml_dir(tmp_path: Path, nets: list[Net]) -> Path:
    folder = tmp_path / "nets"
    folder.mkdir()
    for n in nets:
        (folder / f"{n.name}.pnml").write_bytes(render_pnml(n))
    (folder / "manifest.json").write_text(json.dumps({
        "format": 1, "start": ["start"],
        "nets": [{"name": n.name, "file": f"{n.name}.pnml"} for n in nets]}))
    return folder


def test_the_command_draws_a_folder_of_nets(tmp_path: Path, nets: list[Net],
                                             capsys: pytest.CaptureFixture[str]) -> None:
    folder = _pnml_dir(tmp_path, nets)
    assert cli.main(["diagram", str(folder), "-o", str(tmp_path / "out")]) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [
        "crosswalk.svg", "hierarchy.svg", "selector.svg", "start.svg"]
    assert "wrote 4 files for 3 nets" in capsys.readouterr().out


def test_a_broken_net_file_is_a_clear_error_and_the_others_are_still_drawn(
        tmp_path: Path, nets: list[Net], capsys: pytest.CaptureFixture[str]) -> None:
    folder = _pnml_dir(tmp_path, nets)
    (folder / "broken.pnml").write_text("<pnml><net")
    assert cli.main(["diagram", str(folder), "-o", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert "broken.pnml" in err and "Traceback" not in err
    assert (tmp_path / "out" / "crosswalk.svg").is_file()


def test_a_missing_input_is_a_clear_io_error(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["diagram", str(tmp_path / "nope"), "-o", str(tmp_path / "o")]) == 2
    assert "nope: error[io-error] no such file or folder" in capsys.readouterr().err


def test_no_layout_engine_is_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RULELANG_DOT", "/nonexistent/dot")
    with pytest.raises(layout.DiagramError, match="failed"):
        diagram.render_dot(diagram.net_dot(crosswalk_net()))


def test_the_shipped_nets_all_draw_with_every_element(tmp_path: Path) -> None:
    shipped = REPO / "generated_nets"
    loaded = diagram.load_nets([shipped])
    assert not loaded.problems and loaded.nets
    diagram.write_diagrams(loaded.nets, tmp_path)
    for net in loaded.nets:
        ids = diagram.svg_ids((tmp_path / f"{diagram.file_stem(net.name)}.svg").read_bytes())
        assert ids["place"] == {p.id for p in net.places}
        assert ids["transition"] == {t.id for t in net.transitions}


def test_format_dot_writes_the_graphviz_source_that_lays_out_to_the_nets(tmp_path: Path) -> None:
    out = tmp_path / "dot"
    assert cli.main(["diagram", str(REPO / "generated_nets"), "-o", str(out), "--format", "dot"]) == 0
    nets = {n.name: n for n in diagram.load_nets([(REPO / "generated_nets")]).nets}
    assert {p.stem for p in out.glob("*.dot")} == set(nets) | {"hierarchy"}
    assert not list(out.glob("*.svg"))
    stop = (out / "stop.dot").read_text()
    assert stop.startswith('digraph "stop"')
    svg = diagram.render_dot(stop, "svg")  # another tool (here: dot itself) lays it out
    for p in nets["stop"].places:
        assert p.id.encode() in svg


# --------------------------------------------------------------------------- the layout in the PNML

# The engine's JSON gives a node's width in inches to 1/10000, so a bar's centre computed from
# it may be off the SVG's by that much (0.0072 pt per half width); 0.1 pt is far below a pixel.
AGREE_PT = 0.1


def svg_boxes(svg: bytes) -> dict[str, Box]:
    """Node id -> the box the SVG draws: a place's (outer) circle, a transition's black bar,
    in the PNML's axes (the SVG's y is drawn upwards from its bottom margin)."""
    root = diagram.parse_svg(svg)
    graph = root.find(f"{{{diagram.SVG_NS}}}g")
    assert graph is not None
    tx, ty = (float(v) for v in graph.get("transform", "").split("translate(")[1]
              .rstrip(")").replace(",", " ").split())
    assert tx == 4  # the SVG's margin, the same on every side
    out: dict[str, Box] = {}
    for group in root.iter(f"{{{diagram.SVG_NS}}}g"):
        classes = (group.get("class") or "").split()
        if "place" in classes:
            circle = max(group.iter(f"{{{diagram.SVG_NS}}}ellipse"),
                         key=lambda e: float(e.get("rx", "0")))
            x, y = float(circle.get("cx", "")), float(circle.get("cy", ""))
            w, h = 2 * float(circle.get("rx", "")), 2 * float(circle.get("ry", ""))
        elif "transition" in classes:
            (bar,) = [p for p in group.iter(f"{{{diagram.SVG_NS}}}polygon")
                      if p.get("fill") == "black"]
            xs, ys = zip(*(map(float, pt.split(",")) for pt in bar.get("points", "").split()),
                         strict=True)
            x, y = (min(xs) + max(xs)) / 2, (min(ys) + max(ys)) / 2
            w, h = max(xs) - min(xs), max(ys) - min(ys)
        else:
            continue
        out[group.get("id", "")] = Box(x, y + ty - tx, w, h)
    return out


def test_every_net_file_carries_its_diagram_layout_and_the_positions_round_trip() -> None:
    files = sorted((REPO / "generated_nets").glob("*.pnml"))
    nets = [read_pnml(f.read_bytes())[0] for f in files]
    fresh = layout.positions(nets)  # the layout of the nets as read back from the files
    for f, net in zip(files, nets, strict=True):
        boxes = read_graphics(f.read_bytes())
        assert set(boxes) == {p.id for p in net.places} | {t.id for t in net.transitions}
        assert boxes == fresh[net.name], f.name  # written, read back, laid out again: equal
        spots = {(b.x, b.y) for b in boxes.values()}
        assert len(spots) == len(boxes), f"{f.name}: two nodes at one spot"
        assert all(b.x > 0 and b.y > 0 for b in boxes.values())


def test_the_diagram_draws_every_node_where_the_pnml_puts_it(tmp_path: Path) -> None:
    assert cli.main(["diagram", str(REPO / "generated_nets"), "-o", str(tmp_path)]) == 0
    for f in sorted((REPO / "generated_nets").glob("*.pnml")):
        pnml = read_graphics(f.read_bytes())
        drawn = svg_boxes((tmp_path / f"{f.stem}.svg").read_bytes())
        assert set(drawn) == set(pnml), f.name
        for node, box in pnml.items():
            got = drawn[node]
            assert abs(got.x - box.x) <= AGREE_PT, (node, got, box)
            assert abs(got.y - box.y) <= AGREE_PT, (node, got, box)
            assert abs(got.width - box.width) <= AGREE_PT, (node, got, box)
            assert abs(got.height - box.height) <= AGREE_PT, (node, got, box)


def test_a_compile_without_the_layout_engine_warns_and_lays_the_nets_out_in_layers(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # The <graphics> are optional in PNML: a compile never fails on the layout (issue 23).
    monkeypatch.setenv("RULELANG_DOT", str(tmp_path / "no-dot"))
    assert cli.main(["compile", str(REPO / "rules"), "-o", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "warning[layout-fallback]" in err and "Traceback" not in err
    for f in sorted((tmp_path / "out").glob("*.pnml")):
        net = read_pnml(f.read_bytes())[0]
        assert read_graphics(f.read_bytes()) == layout.layered_boxes(net), f.name
    # and the drawing tools, which need the engine, still say so
    assert cli.main(["diagram", str(tmp_path / "out"), "-o", str(tmp_path / "svg")]) == 2
