"""Loading compiled nets: hashes, hostile and malformed files, bindings; the rest keeps running."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Any

import pytest

from dispatcher.deploy.loader import Bundle, load_bundle, load_net_bytes
from dispatcher.engine.executive import Effect, Engine, Status
from dispatcher.engine.program import ProgramError
from rulecore.pnml import PnmlError

ROOT = Path(__file__).resolve().parents[1]
NETS = ROOT / "generated_nets"

BILLION_LAUGHS = b"""<?xml version="1.0"?>
<!DOCTYPE pnml [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol4 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
]>
<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml"><net id="crosswalk"
 type="http://www.pnml.org/version-2009/grammar/ptnet"><name><text>&lol4;</text></name>
 <page id="p"/></net></pnml>
"""
EXTERNAL_ENTITY = b"""<?xml version="1.0"?>
<!DOCTYPE pnml [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>
<pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml"><net id="crosswalk"
 type="http://www.pnml.org/version-2009/grammar/ptnet"><name><text>&xxe;</text></name>
 <page id="p"/></net></pnml>
"""


@pytest.fixture
def nets_dir(tmp_path: Path) -> Path:
    """A private copy of the compiled nets, to tamper with."""
    dst = tmp_path / "nets"
    shutil.copytree(NETS, dst)
    return dst


def rewrite(nets_dir: Path, name: str, data: bytes, fix_hash: bool = True) -> None:
    """Replace a net file; with `fix_hash` the manifest is updated so only content is bad."""
    (nets_dir / f"{name}.pnml").write_bytes(data)
    if fix_hash:
        manifest = json.loads((nets_dir / "manifest.json").read_text())
        for entry in manifest["nets"]:
            if entry["name"] == name:
                entry["sha256"] = hashlib.sha256(data).hexdigest()
        (nets_dir / "manifest.json").write_text(json.dumps(manifest))


def codes(bundle: Bundle) -> list[tuple[str, str | None]]:
    return [(d.code, d.net) for d in bundle.diagnostics]


def test_the_compiled_rules_load_without_a_diagnostic() -> None:
    bundle = load_bundle(NETS)
    assert bundle.diagnostics == []
    assert set(bundle.programs) >= {"start", "selector", "crosswalk", "stop", "yield",
                                    "traffic_light", "overtaking"}
    assert bundle.start == ["start"]
    assert bundle.topic_types()["/event_monitor/merge"] == "rulelang_msgs/msg/MergeReading"


def test_a_bundles_command_topics_are_the_interfaces_and_every_nets_commands() -> None:
    bundle = load_bundle(NETS)
    commands = bundle.command_topics()
    assert commands["/local_nav/emergency_stop"] == "std_msgs/msg/Empty"
    for prog in bundle.programs.values():
        assert {c.topic: c.type for c in prog.net.commands}.items() <= commands.items()
    assert set(dict(bundle.commands.values())) <= set(commands)
    assert "/event_monitor/merge" not in commands  # an event, not a command


@pytest.mark.parametrize("data, code, fragment", [
    (BILLION_LAUGHS, "net-rejected", "DTDs and entity declarations are not allowed"),
    (EXTERNAL_ENTITY, "net-rejected", "DTDs and entity declarations are not allowed"),
    (b"<?xml version='1.0'?><pnml xmlns='http://www.pnml.org/version-2009/grammar/pnml'><net",
     "net-rejected", "not well-formed XML"),
    (b"<html><body>hello</body></html>", "net-rejected", "not PNML 2009 <pnml>"),
    (b"\xff\xfe garbage", "net-rejected", "pnml-xml"),
], ids=["entity-expansion", "external-entity", "truncated", "not-pnml", "binary"])
def test_a_hostile_or_malformed_file_is_rejected_and_the_others_load(
        nets_dir: Path, data: bytes, code: str, fragment: str) -> None:
    rewrite(nets_dir, "crosswalk", data)
    bundle = load_bundle(nets_dir)
    assert "crosswalk" not in bundle.programs
    assert {"start", "selector", "stop", "yield"} <= set(bundle.programs)
    rejected = [d for d in bundle.diagnostics if d.code == code]
    assert len(rejected) == 1 and fragment in rejected[0].message
    assert rejected[0].file == "crosswalk.pnml"
    # the selector runs the crosswalk: that is a warning, not a refusal of the selector
    assert ("net-not-loaded", "selector") in codes(bundle)


def test_the_truncated_real_file_is_rejected(nets_dir: Path) -> None:
    data = (nets_dir / "stop.pnml").read_bytes()
    rewrite(nets_dir, "stop", data[: len(data) // 2])
    bundle = load_bundle(nets_dir)
    assert "stop" not in bundle.programs and "crosswalk" in bundle.programs
    assert "not well-formed XML" in bundle.errors[0].message


def test_a_file_changed_after_compiling_fails_its_hash(nets_dir: Path) -> None:
    data = (nets_dir / "stop.pnml").read_bytes().replace(b"30.0", b"300.0")
    rewrite(nets_dir, "stop", data, fix_hash=False)
    bundle = load_bundle(nets_dir)
    assert codes(bundle) == [("net-hash-mismatch", "stop"), ("net-not-loaded", "selector")]
    assert "sha256" in bundle.errors[0].message
    assert "stop" not in bundle.programs and len(bundle.programs) == len(list(nets_dir.glob("*.pnml"))) - 1


def test_wrong_bindings_are_rejected(nets_dir: Path) -> None:
    data = (nets_dir / "stop.pnml").read_bytes()
    assert b"\"local_nav/velocity\"" in data
    rewrite(nets_dir, "stop", data.replace(b"\"local_nav/velocity\"", b"\"local_nav/speed\""))
    bundle = load_bundle(nets_dir)
    (err,) = bundle.errors
    assert err.code == "net-rejected" and err.net == "stop"
    assert "event 'velocity' is bound to /local_nav/speed" in err.message
    assert "the manifest says /local_nav/velocity" in err.message


def test_a_net_that_reads_an_undeclared_name_is_rejected(nets_dir: Path) -> None:
    data = (nets_dir / "stop.pnml").read_bytes()
    assert b'kind="param" name="hold_time"' in data
    rewrite(nets_dir, "stop", data.replace(b'kind="param" name="hold_time"',
                                           b'kind="param" name="hold_tme"'))
    bundle = load_bundle(nets_dir)
    (err,) = bundle.errors
    assert "parameter 'hold_tme' is used but not declared" in err.message


def test_a_file_name_leaving_the_directory_is_refused(nets_dir: Path) -> None:
    manifest = json.loads((nets_dir / "manifest.json").read_text())
    manifest["nets"][0]["file"] = "../outside.pnml"
    (nets_dir / "manifest.json").write_text(json.dumps(manifest))
    bundle = load_bundle(nets_dir)
    assert bundle.errors[0].code == "net-rejected"
    assert "not a plain *.pnml name" in bundle.errors[0].message


def test_a_symlink_out_of_the_directory_is_refused(nets_dir: Path, tmp_path: Path) -> None:
    outside = tmp_path / "outside.pnml"
    shutil.copy(nets_dir / "yield.pnml", outside)
    (nets_dir / "yield.pnml").unlink()
    (nets_dir / "yield.pnml").symlink_to(outside)
    bundle = load_bundle(nets_dir)
    assert codes(bundle)[0] == ("net-rejected", "yield")
    assert "points outside" in bundle.errors[0].message


def test_a_missing_file_is_reported(nets_dir: Path) -> None:
    (nets_dir / "overtaking.pnml").unlink()
    bundle = load_bundle(nets_dir)
    assert codes(bundle)[0] == ("net-rejected", "overtaking")
    assert "No such file" in bundle.errors[0].message


@pytest.mark.parametrize("text, fragment", [
    ("{not json", "is not valid JSON"),
    ('{"format": 2, "nets": []}', "not a format-1"),
    ('{"format": 1}', "no list of nets"),
    ('{"format": 1, "nets": [], "start": "start"}', "'start' must be a list"),
])
def test_a_bad_manifest_loads_nothing_and_says_why(nets_dir: Path, text: str,
                                                   fragment: str) -> None:
    (nets_dir / "manifest.json").write_text(text)
    bundle = load_bundle(nets_dir)
    assert bundle.programs == {}
    (d,) = bundle.diagnostics
    assert d.code == "manifest-unreadable" and fragment in d.message


def test_no_manifest_at_all(tmp_path: Path) -> None:
    bundle = load_bundle(tmp_path)
    assert bundle.diagnostics[0].code == "manifest-unreadable"
    assert "run `rulelang compile rules -o" in (bundle.diagnostics[0].help or "")


def test_a_rejected_start_net_is_an_error(nets_dir: Path) -> None:
    rewrite(nets_dir, "start", b"<oops/>")
    bundle = load_bundle(nets_dir)
    assert ("start-not-loaded", None) in codes(bundle)
    assert bundle.start == []


def test_load_net_bytes_parses_one_document() -> None:
    prog = load_net_bytes((NETS / "crosswalk.pnml").read_bytes())
    assert prog.name == "crosswalk"
    with pytest.raises(PnmlError):
        load_net_bytes(BILLION_LAUGHS)
    with pytest.raises((PnmlError, ProgramError)):
        load_net_bytes(b"<pnml xmlns='http://www.pnml.org/version-2009/grammar/pnml'/>")


class Recorder:
    def __init__(self) -> None:
        self.t = 0.0
        self.effects: list[Effect] = []
        self.statuses: list[Status] = []

    def engine(self, bundle: Bundle) -> Engine:
        return Engine(bundle.programs.values(), clock=lambda: self.t,
                      on_effect=self.effects.append, on_status=self.statuses.append)

    def send(self, engine: Engine, t: float, topic: str, data: dict[str, Any]) -> None:
        self.t = t
        engine.on_message(topic, data)


STOP_SIGN = {"kind": "stop", "id": 7, "distance": 20.0, "position": {"x": 1.0, "y": 0.0, "z": 0.0}}


def test_a_rejected_behaviour_leaves_the_others_running(nets_dir: Path) -> None:
    rewrite(nets_dir, "crosswalk", EXTERNAL_ENTITY)
    bundle = load_bundle(nets_dir)
    rec = Recorder()
    engine = rec.engine(bundle)
    engine.start_default(bundle.start)
    rec.send(engine, 1.0, "/user_gui/go_to_point", {"pose": {}})
    rec.send(engine, 2.0, "/user_gui/start", {})
    rec.t = 3.0
    engine.advance()
    rec.send(engine, 4.0, "/map_manager/next_element", STOP_SIGN)
    rec.t = 5.0
    engine.advance()
    assert engine.marking("stop") == [("stop",)]
    assert [e.command for e in rec.effects if e.net == "stop"] == ["watch", "stop_at_line"]


def test_swapping_in_a_bundle_with_a_bad_file_keeps_running_instances(nets_dir: Path) -> None:
    rec = Recorder()
    engine = rec.engine(load_bundle(NETS))
    engine.start_default(["start"])
    rec.send(engine, 1.0, "/user_gui/go_to_point", {"pose": {}})
    rec.send(engine, 2.0, "/user_gui/start", {})
    rec.send(engine, 3.0, "/map_manager/next_element", {**STOP_SIGN, "kind": "crosswalk"})
    rec.t = 4.0
    engine.advance()
    assert engine.marking("crosswalk") == [("watch_for_pedestrians",)]
    rewrite(nets_dir, "crosswalk", BILLION_LAUGHS)
    new = load_bundle(nets_dir)
    assert new.errors and "crosswalk" not in new.programs
    engine.swap(new.programs.values())
    # the running crosswalk finishes on its own version
    # (before the 2 s confirmation would stop it anyway)
    rec.send(engine, 4.5, "/event_monitor/pedestrian",
             {"element_id": STOP_SIGN["id"], "present": True})
    assert engine.marking("crosswalk") == [("stop",)]
    assert engine.marking("selector") == [("select",)]  # always: behaviours run beside it


def test_the_car_monitors_and_speed_commands_come_from_the_shipped_nets_bindings() -> None:
    from rulecore.car import monitor_topics, speed_commands, topic_modules

    nets = list(load_bundle(NETS).nets.values())
    monitors = monitor_topics(nets)
    # the topics of the module the monitor requests go to (car.rl's event_monitor), by name
    assert monitors["/event_monitor/pedestrian"] == "pedestrian"
    assert monitors["/event_monitor/merge"] == "merge"
    assert "/event_monitor/request" not in monitors  # a command, not a monitor
    assert all(topic_modules(nets)[t] == "event_monitor" for t in monitors)
    assert speed_commands(nets)["/local_nav/max_speed"] == "reduce_speed"
