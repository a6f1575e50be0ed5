"""The review site: one page per net with diagram, source, bindings, timers, params, findings."""

from __future__ import annotations

from pathlib import Path

import pytest
from lxml import etree, html
from review_nets import all_nets

from rulecore.diagnostics import Diagnostic, Span
from rulecore.netmodel import Net
from rulecore.pnml import read_pnml
from rulecore.pnml_write import render_pnml
from rulelang import cli
from rulelang.tools import review

REPO = Path(__file__).resolve().parent.parent
SVG = "{http://www.w3.org/2000/svg}"
RULE = """# a made-up rule file, long enough for the source map
behaviour crosswalk {
""" + "\n".join(f"  line {i}" for i in range(3, 40)) + "\n}\n"


@pytest.fixture(scope="module")
def nets() -> list[Net]:
    return [read_pnml(render_pnml(n))[0] for n in all_nets()]


@pytest.fixture(scope="module")
def site_dir(nets: list[Net], tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("review")
    (root / "rules").mkdir()
    (root / "rules" / "crosswalk.rl").write_text(RULE)
    finding = Diagnostic("deadlock", "error", "the net can get stuck in stop",
                         span=Span.point("rules/crosswalk.rl", 20, 3), net="crosswalk",
                         element="crosswalk.p.stop", witness=("ini_done", "pedestrian"))
    checker = {
        "crosswalk": review.CheckerResult(True, findings=[finding], stats={
            "places": 5, "transitions": 7, "reachable_markings": 5, "edges": 7,
            "seconds": 0.001}),
        "start": review.CheckerResult(True, stats={"reachable_markings": 3}),
    }
    site = review.build_site(nets, start=["start"], source_roots=[root], results=checker)
    review.write_site(site, root / "site")
    return root / "site"


def _page(site_dir: Path, name: str) -> html.HtmlElement:
    return html.fromstring((site_dir / name).read_bytes())


def _table(page: html.HtmlElement, table_id: str) -> list[list[str]]:
    table = page.get_element_by_id(table_id)
    return [[" ".join(c.text_content().split()) for c in tr.xpath("./th|./td")]
            for tr in table.xpath(".//tr")]


def test_the_site_has_an_index_and_a_page_per_net(site_dir: Path) -> None:
    assert sorted(p.name for p in site_dir.iterdir()) == [
        "crosswalk.html", "index.html", "selector.html", "start.html"]
    index = _page(site_dir, "index.html")
    assert {a.get("href") for a in index.xpath("//div[@class='grid']//h3/a")} == {
        "crosswalk.html", "selector.html", "start.html"}


def test_the_index_shows_the_hierarchy_linked_to_the_pages(site_dir: Path) -> None:
    index = _page(site_dir, "index.html")
    hierarchy = index.get_element_by_id("hierarchy")
    links = {a.get("{http://www.w3.org/1999/xlink}href") or a.get("xlink:href")
             for a in hierarchy.iter("{*}a", "a")}
    assert {"start.html", "selector.html", "crosswalk.html"} <= links
    assert "run.start.selector" in {g.get("id") for g in hierarchy.iter("{*}g", "g")}


@pytest.mark.parametrize("name", ["start", "selector", "crosswalk"])
def test_each_page_inlines_the_diagram_with_every_place_and_transition(
        site_dir: Path, nets: list[Net], name: str) -> None:
    net = next(n for n in nets if n.name == name)
    page = _page(site_dir, f"{name}.html")
    ids = {g.get("id") for g in page.get_element_by_id("diagram").iter("{*}g", "g")}
    assert {p.id for p in net.places} <= ids
    assert {t.id for t in net.transitions} <= ids


def test_bindings_timers_and_parameters_are_tabled(site_dir: Path) -> None:
    page = _page(site_dir, "crosswalk.html")
    events = _table(page, "events")
    assert events[0][:5] == ["event", "topic", "type", "where", "guards (transition: trigger)"]
    ped = next(r for r in events if r[0] == "pedestrian")
    assert ped[1:4] == ["/event_monitor/pedestrian", "std_msgs/msg/Bool", "pedestrian.data == true"]
    assert "person_on_crossing: pedestrian" in ped[4]
    commands = _table(page, "commands")
    follow = next(r for r in commands if r[0] == "follow_path")
    assert follow[1] == "/local_nav/follow_path"
    assert "entering proceed: follow_path(data=slow_speed)" in follow[3]
    timers = _table(page, "timers")
    assert ["ini", "0.3 s", "entering ini", "", "ini_done"] == timers[1][:5]
    assert timers[2][:2] == ["confirm", "confirm_timeout s"]
    params = _table(page, "params")
    assert ["slow_speed", "float", "3.0"] == params[1][:3]
    activation = {r[0]: r[1] for r in _table(page, "activation")}
    assert activation["priority"] == "2"
    assert 'next_element.kind == "crosswalk"' in activation["when"]


def test_the_rule_source_is_numbered_and_the_diagram_links_into_it(site_dir: Path) -> None:
    page = _page(site_dir, "crosswalk.html")
    row = page.get_element_by_id("L12")
    assert row.text_content().startswith("12")
    assert "watch" in row.xpath("./td[@class='el']")[0].text_content()
    hrefs = {a.get("{http://www.w3.org/1999/xlink}href") or a.get("xlink:href")
             for a in page.get_element_by_id("diagram").iter("{*}a", "a")}
    assert "#L12" in hrefs  # the place watch is defined on line 12
    assert "selector.html" not in hrefs  # crosswalk runs nothing


def test_checker_findings_and_statistics_are_shown(site_dir: Path) -> None:
    page = _page(site_dir, "crosswalk.html")
    findings = _table(page, "findings")
    assert findings[1][:3] == ["error", "deadlock", "the net can get stuck in stop"]
    assert findings[1][3] == "rules/crosswalk.rl:20"
    assert findings[1][4] == "ini_done → pedestrian"
    stats = _table(page, "stats")
    assert stats[0][:3] == ["places", "transitions", "reachable markings"]
    assert stats[1][:3] == ["5", "7", "5"]
    index = _page(site_dir, "index.html")
    assert "1 error" in index.get_element_by_id("card-crosswalk").text_content()
    assert "no findings" in index.get_element_by_id("card-start").text_content()
    assert "not checked" in index.get_element_by_id("card-selector").text_content()


def test_the_site_needs_no_server_and_no_internet(site_dir: Path) -> None:
    for page_file in site_dir.iterdir():
        page = _page(site_dir, page_file.name)
        for el in page.iter():
            if not isinstance(el.tag, str):
                continue
            for attr in ("src", "href", "{http://www.w3.org/1999/xlink}href", "xlink:href"):
                value = el.get(attr)
                if value is not None:
                    assert "://" not in value and not value.startswith("//"), (page_file, value)
        assert not page.xpath("//script[@src]|//link[@rel='stylesheet']")


def test_without_the_checker_the_page_says_it_was_not_checked(nets: list[Net],
                                                              tmp_path: Path) -> None:
    checker = {n.name: review.CheckerResult(False, "the checker is not available") for n in nets}
    site = review.build_site(nets, results=checker)
    pages = review.render_site(site)
    assert "Not checked: the checker is not available." in pages["crosswalk.html"]
    # no rule source found: said, not crashed
    assert "is not available here" in pages["selector.html"]


def test_the_command_writes_the_site(tmp_path: Path, nets: list[Net],
                                     capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "nets"
    folder.mkdir()
    for n in nets:
        (folder / f"{n.name}.pnml").write_bytes(render_pnml(n))
    assert cli.main(["review", str(folder), "-o", str(tmp_path / "site")]) == 0
    assert (tmp_path / "site" / "index.html").is_file()
    assert "open" in capsys.readouterr().out
    etree.fromstring((tmp_path / "site" / "crosswalk.html").read_bytes(), etree.HTMLParser())


def test_the_shipped_rules_review(tmp_path: Path) -> None:
    assert cli.main(["review", str(REPO / "rules"), "-o", str(tmp_path / "site")]) == 0
    assert (tmp_path / "site" / "crosswalk.html").is_file()


def test_the_real_checker_findings_reach_the_page(nets: list[Net]) -> None:
    import dataclasses

    crosswalk = next(n for n in nets if n.name == "crosswalk")
    # Without `crossing_clear`, a stopped car never leaves `stop`: a deadlock.
    stuck = dataclasses.replace(crosswalk, transitions=tuple(
        t for t in crosswalk.transitions if t.name != "crossing_clear"))
    site = review.build_site([stuck])
    page = html.fromstring(review.render_site(site)["crosswalk.html"])
    rows = _table(page, "findings")
    deadlock = next(r for r in rows if r[1] == "deadlock")
    assert deadlock[0] == "error" and "stop" in deadlock[2]
    assert deadlock[4] == "ini_done → pedestrian"
    assert _table(page, "stats")[1][2] == "5"  # reachable markings


def test_rules_with_errors_are_reported_and_nothing_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rules = tmp_path / "rules"
    rules.mkdir()
    (rules / "car.rl").write_text((REPO / "rules" / "car.rl").read_text())
    stop = (REPO / "rules" / "stop.rl").read_text().replace("on safe_merge ->", "on safe_mrge ->")
    (rules / "stop.rl").write_text(stop)
    assert cli.main(["review", str(rules), "-o", str(tmp_path / "site")]) == 1
    err = capsys.readouterr().err
    assert "error[unknown-event] unknown event 'safe_mrge'" in err
    assert "did you mean 'safe_merge'?" in err and "Traceback" not in err
    assert not (tmp_path / "site").exists()
