"""Diagnostics for mistakes in rules: codes, positions, hints, and the rendered text."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from rulecore.diagnostics import Diagnostic, SourceCache, render_all
from rulelang.compiler.compile import compile_paths

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture
def rules(tmp_path: Path) -> Path:
    """A rules folder with the shipped car interface, for broken behaviours to import."""
    folder = tmp_path / "rules"
    folder.mkdir()
    (folder / "car.rl").write_text((ROOT / "rules" / "car.rl").read_text())
    (tmp_path / "interfaces").symlink_to(ROOT / "interfaces")
    return folder


def diagnose(rules: Path, name: str, text: str) -> list[Diagnostic]:
    (rules / f"{name}.rl").write_text(text)
    return compile_paths([rules / f"{name}.rl"]).diagnostics


def where(d: Diagnostic) -> tuple[str, int, int]:
    assert d.span is not None
    return d.code, d.span.line, d.span.col


BASE = """import car
behaviour b {{
  activate on next_element when next_element.kind == "school_zone"
  input element : rulelang_msgs/msg/RegulatoryElement
  param slow_speed = 3.0
{body}
}}
"""


def test_a_misspelt_event_gets_its_position_and_a_did_you_mean(rules: Path) -> None:
    (d,) = diagnose(rules, "b", BASE.format(body="  state s {\n    on pedestrain -> END\n  }"))
    assert where(d) == ("unknown-event", 7, 8)
    assert d.help == "did you mean 'pedestrian'?"


def test_a_misspelt_state_and_parameter_get_hints(rules: Path) -> None:
    body = ("  state slow {\n    entry { send reduce_speed(data = slow_sped) }\n"
            "    on pedestrian -> sloww\n    on no_pedestrian -> END\n  }")
    ds = diagnose(rules, "b", BASE.format(body=body))
    assert [where(d) for d in ds] == [("unknown-name", 7, 38), ("unknown-state", 8, 22)]
    assert ds[0].help == "did you mean 'slow_speed'?"
    assert ds[1].help == "did you mean 'slow'?"


def test_an_unknown_command_field_and_function_are_reported(rules: Path) -> None:
    body = ("  state s {\n    entry { sendd_x() }\n    on pose -> END\n  }")
    ds = diagnose(rules, "b", BASE.format(body=body))
    assert [d.code for d in ds] == ["syntax-error"]
    body = ("  state s {\n    entry { send reduce_sped(data = 1.0) }\n"
            "    on velocity when velocity.speed > 1.0 -> END\n"
            "    on pose when distanse(pose, element.position) < 3.0 -> END\n  }")
    ds = diagnose(rules, "b", BASE.format(body=body))
    assert [where(d) for d in ds] == [("unknown-command", 7, 18), ("unknown-field", 8, 31),
                                      ("unknown-function", 9, 18)]
    assert ds[0].help == "did you mean 'reduce_speed'?"
    assert ds[1].help == "known fields: data"
    assert ds[2].help == "did you mean 'distance'?"


def test_type_errors_in_guards_are_reported_with_what_was_expected(rules: Path) -> None:
    body = ('  state s {\n    on velocity when velocity.data == "zero" -> END\n'
            "    on pose when pose.pose.position.x -> END\n"
            "    on next_element when next_element.kind < 3 -> END\n"
            "    on velocity when velocity.data > 1 and 2 -> END\n  }")
    ds = diagnose(rules, "b", BASE.format(body=body))
    assert [where(d) for d in ds] == [("type-mismatch", 7, 22), ("guard-not-bool", 8, 18),
                                      ("type-mismatch", 9, 26), ("type-mismatch", 10, 44)]
    assert "a float and a string" in ds[0].message


def test_a_command_field_of_the_wrong_type_is_an_assign_type_error(rules: Path) -> None:
    body = '  state s {\n    entry { send reduce_speed(data = "fast") }\n    on pose -> END\n  }'
    (d,) = diagnose(rules, "b", BASE.format(body=body))
    assert where(d) == ("assign-type", 7, 38)
    assert d.message == "reduce_speed.data is a float, cannot take a string"


def test_a_behaviour_that_never_ends_is_told_to_reach_end(rules: Path) -> None:
    (d,) = diagnose(rules, "b", BASE.format(body="  state s {\n    on pose -> s\n  }"))
    assert where(d) == ("missing-end", 2, 11)


def test_several_errors_in_one_file_are_all_reported(rules: Path) -> None:
    body = ("  state s {\n    on pedestrain -> stp\n"
            "    on timeout nothing -> END\n"
            "    on velocity when velocity.data == true -> END\n  }")
    ds = diagnose(rules, "b", BASE.format(body=body))
    assert [d.code for d in ds] == ["unknown-event", "unknown-state", "unknown-timer",
                                    "type-mismatch"]
    assert all(d.span is not None and d.span.file.endswith("b.rl") for d in ds)


def test_interface_mistakes_bad_topic_and_type_names(rules: Path) -> None:
    (rules / "extra.rl").write_text("interface extra {\n  module m {\n"
                                    "    event e1 : std_msgs/Float64 on /a/b\n"
                                    "    event e2 : std_msgs/msg/Float64 on /a//b\n"
                                    "    event e3 : std_msgs/msg/Float64 on /2a\n  }\n}\n")
    ds = compile_paths([rules / "extra.rl"]).diagnostics
    assert [where(d) for d in ds] == [("bad-message-type", 3, 16), ("bad-topic", 4, 40),
                                      ("bad-topic", 5, 40)]


@pytest.mark.parametrize("topic", ["/a/b", "/a__b", "/a/_b", "/x/{ns}", "/2a", "/a/~x", "/a//b",
                                   "a/b", "a", "~/a", "2a/b", "a/"])
def test_the_compiler_and_the_checker_judge_a_topic_with_the_one_validator(
        rules: Path, topic: str) -> None:
    from rulecore.bindings import topic_problem

    (rules / "extra.rl").write_text("interface extra {\n  module m {\n"
                                    f"    event e1 : std_msgs/msg/Float64 on {topic}\n  }}\n}}\n")
    codes = [d.code for d in compile_paths([rules / "extra.rl"]).diagnostics]
    # the interface takes absolute and relative names, without ~ or {substitution}; the
    # checker takes any valid name
    assert ("bad-topic" in codes) == (topic_problem(topic, interface=True) is not None)
    if topic_problem(topic) is not None:
        assert "bad-topic" in codes


def test_an_interface_topic_may_be_relative_but_not_private_or_substituted() -> None:
    from rulecore.bindings import topic_problem

    assert topic_problem("local_nav/velocity", interface=True) is None
    assert topic_problem("~/velocity", interface=True) is not None
    assert topic_problem("{ns}/velocity", interface=True) is not None
    assert topic_problem("local_nav/velocity", absolute=True) is not None


def test_repeated_underscores_are_refused_in_every_stage() -> None:
    from rulecore.bindings import topic_problem

    assert topic_problem("/a__b") is not None and topic_problem("/a__b", interface=True)


def test_an_import_of_a_missing_file_and_a_file_name_mismatch(rules: Path) -> None:
    ds = diagnose(rules, "wrong", "import cars\ntask other { forever\n  state s }\n")
    assert [d.code for d in ds] == ["import-not-found", "file-name-mismatch"]
    assert ds[0].help is not None


def test_the_rendered_text_has_location_caret_code_and_help(rules: Path) -> None:
    text = BASE.format(body="  state s {\n    on pedestrain -> END\n  }")
    ds = diagnose(rules, "b", text)
    rendered = render_all(ds, SourceCache({ds[0].span.file: text}))  # type: ignore[union-attr]
    file = ds[0].span.file  # type: ignore[union-attr]
    assert rendered == (
        f"{file}:7:8: error[unknown-event] unknown event 'pedestrain'\n"
        "  |\n"
        "7 |     on pedestrain -> END\n"
        "  |        ^^^^^^^^^^\n"
        "  = help: did you mean 'pedestrian'?\n"
        "\n"
        "1 error, 0 warnings")


BROKEN = [
    "behaviour {",
    "behaviour b { state s { on e -> } }",
    'import car\nbehaviour b { doc "x\n}',
    "\x00\x01binary",
    "import car\nbehaviour b { activate on pose when 1 + true state s { on pose -> END } }",
    "task t { state s { on e when (((((((( -> END } }",
]


@pytest.mark.parametrize("text", BROKEN)
def test_the_command_line_never_prints_a_traceback(rules: Path, text: str) -> None:
    (rules / "b.rl").write_text(text)
    proc = subprocess.run([sys.executable, "-m", "rulelang.cli.main", "compile", str(rules / "b.rl"),
                           "-o", str(rules.parent / "out")], check=False, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert "error[" in proc.stderr


def test_a_missing_rules_folder_is_a_usage_error_with_exit_code_2(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "rulelang.cli.main", "compile",
                           str(tmp_path / "nope"), "-o", str(tmp_path / "out")],
                          check=False, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert "no such file or folder" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize("argv", [
    ["compile", "{nope}", "-o", "{out}"], ["compile", "rules", "--check", "{nope}"],
    ["check", "{nope}"], ["diagram", "{nope}", "-o", "{out}"], ["review", "{nope}", "-o", "{out}"],
    ["timeline", "{nope}", "-o", "{out}.png"], ["monitor", "{nope}"],
    ["simulate", "{nope}", "scenarios/stop_intersection.yaml"],
    ["deploy", "{nope}", "{out}"], ["replay", "{nope}"],
    ["drive", "generated_nets", "{nope}", "-o", "{out}"]],
    ids=lambda argv: " ".join(a for a in argv if not a.startswith("{")))
def test_every_command_names_a_missing_path_the_same_way_and_exits_2(
        tmp_path: Path, argv: list[str], capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    from rulelang.cli.main import main

    monkeypatch.chdir(Path(__file__).resolve().parent.parent)
    nope = tmp_path / "nope"
    args = [a.format(nope=nope, out=tmp_path / "out") for a in argv]
    assert main(args) == 2
    captured = capsys.readouterr()
    err = captured.err + captured.out  # check prints its report on stdout
    assert f"{nope}: error[io-error] no such file or folder" in err, err
    assert "<unknown>" not in err and "Traceback" not in err


@pytest.mark.parametrize("case", ["no-rules", "generated-stale", "unreadable-net",
                                  "scenario-invalid", "net-hash-mismatch"])
def test_a_diagnostic_about_a_file_names_it_once(
        tmp_path: Path, case: str, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The file is the diagnostic's location, rendered first; its text does not repeat it."""
    from rulelang.cli.main import main

    monkeypatch.chdir(ROOT)
    nets = tmp_path / "nets"
    shutil.copytree(ROOT / "generated_nets", nets)
    stop = nets / "stop.pnml"
    if case == "no-rules":
        named, argv = tmp_path / "empty", ["compile", str(tmp_path / "empty"), "-o", str(nets)]
        named.mkdir()
    elif case == "scenario-invalid":
        named = tmp_path / "bad.yaml"
        named.write_text("steps: 3\n")
        argv = ["simulate", str(nets), str(named)]
    else:
        named = stop
        stop.write_bytes(stop.read_bytes() + b"<!-- edited -->\n" if case != "unreadable-net"
                         else b"<pnml")
        argv = {"generated-stale": ["compile", "rules", "--check", str(nets)],
                "unreadable-net": ["check", str(nets)],
                "net-hash-mismatch": ["simulate", str(nets), "scenarios/stop_intersection.yaml"],
                }[case]
        if case == "net-hash-mismatch":
            named = Path("stop.pnml")  # the manifest's name for it
    main(argv)
    captured = capsys.readouterr()
    (head,) = [line for line in (captured.err + captured.out).splitlines()
               if f"[{case}]" in line]
    assert head.startswith(f"{named}"), head
    assert head.count(named.name) == 1, head


def test_a_broken_msg_file_is_reported_at_the_messages_from_line(tmp_path: Path) -> None:
    (tmp_path / "pkgs" / "my_msgs" / "msg").mkdir(parents=True)
    (tmp_path / "pkgs" / "my_msgs" / "msg" / "Bad.msg").write_text("@@@ not a field\n")
    (tmp_path / "iface.rl").write_text('interface iface {\n  messages from "pkgs"\n}\n')
    (d,) = compile_paths([tmp_path / "iface.rl"]).diagnostics
    assert where(d) == ("bad-msg-file", 2, 17)
    assert "Bad.msg" in d.message


def test_finally_on_a_net_that_never_ends_is_an_error(rules: Path) -> None:
    ds = diagnose(rules, "t", "import car\ntask t {\n  forever\n  finally { send user_info(data = \"x\") }\n"
                              "  state s { on pose -> s }\n}\n")
    assert [where(d) for d in ds] == [("finally-on-forever", 2, 6)]


def test_qos_mistakes_are_reported_where_they_are_written(rules: Path) -> None:
    (rules / "extra.rl").write_text(
        "interface extra {\n  module m {\n"
        "    event e1 : std_msgs/msg/Bool on /a qos fast\n"
        "    event e2 : std_msgs/msg/Bool on /b qos(reliability = sometimes, depth = 0)\n"
        "    command c1 : std_msgs/msg/Bool on /c qos latched(colour = red, depth = 2,"
        " depth = 3)\n"
        "    event e3 : std_msgs/msg/Bool on /d qos sensor_data where data\n"
        "    event e4 : std_msgs/msg/Bool on /d where not data\n  }\n}\n")
    ds = compile_paths([rules / "extra.rl"]).diagnostics
    assert [where(d) for d in ds] == [("bad-qos", 3, 44), ("bad-qos", 4, 58),
                                      ("bad-qos", 4, 77), ("bad-qos", 5, 54),
                                      ("bad-qos", 5, 79), ("bad-qos", 7, 5)]
    assert "sensor_data" in (ds[0].help or "")


def test_valid_range_mistakes_are_reported_where_they_are_written(rules: Path) -> None:
    (rules / "extra.rl").write_text(
        "interface extra {\n  messages from \"../interfaces\"\n  module m {\n"
        "    event e1 : rulelang_msgs/msg/RegulatoryElement on /a valid kind >= 0\n"
        "    event e2 : rulelang_msgs/msg/RegulatoryElement on /b valid distnce >= 0\n"
        "    event e3 : std_msgs/msg/Float64 on /c valid data == 2, data >= 1e999\n"
        "    event e4 : std_msgs/msg/Float64 on /d where data > 1 valid data >= \"x\"\n"
        "  }\n}\n")
    ds = compile_paths([rules / "extra.rl"]).diagnostics
    assert [where(d) for d in ds] == [
        ("bad-valid-range", 4, 64), ("unknown-field", 5, 64), ("bad-valid-range", 6, 49),
        ("bad-valid-range", 6, 68), ("bad-valid-range", 7, 72)]
    assert "not a number" in ds[0].message and "finite" in ds[3].message


def test_parameter_range_mistakes_are_reported_where_they_are_written(rules: Path) -> None:
    ds = diagnose(rules, "b", BASE.format(body="""  param name = "x" in 1..2
  param upside = 5.0 in 10..1
  param outside = 70.0 in 5..60
  param word = 1.0 in 0..true
  initial state a {
    entry { send reduce_speed(data = upside + outside + word) }
    on element_passed -> END
  }"""))
    assert [where(d) for d in ds] == [("bad-param-range", 6, 20), ("bad-param-range", 7, 22),
                                      ("bad-param-range", 8, 19), ("bad-param-range", 9, 26)]
    assert "only a number has a range" in ds[0].message
    assert "above the high one" in ds[1].message
    assert "the default 70.0 is outside its range 5..60" in ds[2].message
    assert "finite number" in ds[3].message and "LOW..HIGH" in (ds[0].help or "")


def test_a_duration_of_zero_or_less_is_an_error_naming_the_value_and_its_origin(
        rules: Path) -> None:
    ds = diagnose(rules, "b", BASE.format(body="""  param hold = 0.0
  deadline hold
  initial state a {
    entry { start timer t1 after 0 }
    on timeout t1 -> c
  }
  state c {
    entry { start timer t2 after -1.5 }
    on timeout t2 -> d
  }
  state d {
    entry { start timer t3 after hold }
    on timeout t3 -> END
  }"""))
    assert [where(d) for d in ds] == [("duration-not-positive", 7, 12),
                                      ("duration-not-positive", 9, 34),
                                      ("duration-not-positive", 13, 34),
                                      ("duration-not-positive", 17, 34)]
    assert "the deadline waits 0 s" in ds[0].message
    assert "the default of parameter 'hold', at " in ds[0].message
    assert "timer 't1' waits 0 s (the number written here)" in ds[1].message
    assert "timer 't2' waits -1.5 s" in ds[2].message
    assert "never to 0 or less" in (ds[3].help or "")


def test_a_timeout_awaited_where_its_timer_cannot_be_running_is_an_error(rules: Path) -> None:
    ds = diagnose(rules, "b", BASE.format(body="""  initial state a {
    entry { start timer t after 2.0 }
    on pedestrian -> c
    on timeout t -> END
  }
  state c {
    on timeout t -> END
    on no_pedestrian -> END
  }"""))
    assert [where(d) for d in ds] == [("timer-not-running", 12, 16)]
    assert "state 'c' waits for timer 't'" in ds[0].message
    assert "started only in the entry of 'a'" in ds[0].message


def test_a_timer_started_by_the_transition_or_in_a_parallel_branch_may_be_awaited(
        rules: Path) -> None:
    ds = diagnose(rules, "b", BASE.format(body="""  initial state a {
    on pedestrian -> c { start timer t after 2.0 }
    on no_pedestrian -> left, right
  }
  state c { on timeout t -> END }
  state left {
    entry { start timer p after 1.0 }
    on timeout p -> left_done
  }
  state right { on timeout p -> right_done }
  state left_done
  state right_done
  from left_done, right_done on immediately -> END"""))
    assert [d.code for d in ds if d.severity == "error"] == []


# ---------------------------------------------------------------- declared kinds and monitors


def test_a_misspelt_element_kind_is_an_error_with_a_did_you_mean(rules: Path) -> None:
    text = BASE.replace('"school_zone"', '"level_crosing"').format(
        body="  state s {\n    on element_passed -> END\n  }")
    (d,) = diagnose(rules, "b", text)
    assert where(d) == ("unknown-element-kind", 3, 54)
    assert d.help == "did you mean 'level_crossing'?"


def test_a_kind_compared_on_the_element_input_is_checked_too(rules: Path) -> None:
    (d,) = diagnose(rules, "b", BASE.format(
        body='  state s {\n    on element_passed when element.kind != "stp" -> END\n  }'))
    assert d.code == "unknown-element-kind" and d.help == "did you mean 'stop'?"


def test_a_watch_naming_an_undeclared_monitor_is_an_error(rules: Path) -> None:
    (d,) = diagnose(rules, "b", BASE.format(body='''  state s {
    entry { send watch(monitor = "pedestrain", enable = true, element_id = element.id) }
    on element_passed -> END
  }'''))
    assert d.code == "unknown-monitor" and d.help == "did you mean 'pedestrians'?"


def test_a_new_kind_and_monitor_are_one_line_each_in_the_interface(rules: Path) -> None:
    car = rules / "car.rl"
    car.write_text(car.read_text().replace(
        "    monitor left_lane answers left_lane",
        "    monitor left_lane answers left_lane\n    monitor gates answers safe_merge\n"
        "    element kind bus_lane"))
    assert diagnose(rules, "b", BASE.replace('"school_zone"', '"bus_lane"').format(body='''  state s {
    entry { send watch(monitor = "gates", enable = true, element_id = element.id) }
    on element_passed -> END
  }''')) == []


def test_a_monitor_answering_an_unknown_event_is_reported_in_the_interface(rules: Path) -> None:
    car = rules / "car.rl"
    car.write_text(car.read_text().replace("monitor left_lane answers left_lane",
                                           "monitor left_lane answers left_lan"))
    found = diagnose(rules, "b", BASE.format(body="  state s {\n    on element_passed -> END\n  }"))
    assert [(d.code, d.help) for d in found] == [("unknown-event", "did you mean 'left_lane'?")]


# ---------------------------------------------------------------- no silent holes


def test_an_element_reading_without_about_is_an_error_where_it_is_heard(rules: Path) -> None:
    car = rules / "car.rl"
    car.write_text(car.read_text().replace(
        "on event_monitor/pedestrian about element_id where present == true",
        "on event_monitor/pedestrian where present == true"))
    (d,) = diagnose(rules, "b", BASE.format(body="  state s {\n    on pedestrian -> END\n  }"))
    assert where(d) == ("reading-without-about", 7, 8)
    assert d.help is not None and "car.rl:" in d.help


def test_a_behaviour_for_no_element_may_hear_readings_about_any(rules: Path) -> None:
    car = rules / "car.rl"
    car.write_text(car.read_text().replace(
        "on event_monitor/pedestrian about element_id where present == true",
        "on event_monitor/pedestrian where present == true"))
    text = """import car
behaviour b {
  activate on velocity when velocity.data > 100.0
  state s {
    on pedestrian -> END
  }
}
"""
    assert [d.code for d in diagnose(rules, "b", text)] == []


def test_a_mistake_in_the_imported_interface_is_reported_once(rules: Path) -> None:
    car = rules / "car.rl"
    car.write_text(car.read_text().replace("where present == true", "where present == 1"))
    for name in ("b1", "b2", "b3"):
        (rules / f"{name}.rl").write_text(BASE.replace("behaviour b ", f"behaviour {name} ")
                                          .format(body="  state s {\n    on pedestrian -> END\n  }"))
    found = [d for d in compile_paths([rules]).diagnostics if d.code == "type-mismatch"]
    assert len(found) == 1 and found[0].span is not None and found[0].span.file.endswith("car.rl")


def shadowing(rules: Path, guard: str) -> list[Diagnostic]:
    from rulelang.analysis.checker import check_nets

    shutil.copytree(ROOT / "rules", rules, dirs_exist_ok=True)
    (rules / "zone.rl").write_text(f"""import car
behaviour zone {{
  activate on next_element when {guard}
  priority 45
  input element : rulelang_msgs/msg/RegulatoryElement
  initial state inside {{ on element_passed -> END }}
}}
""")
    result = compile_paths([rules])
    assert result.ok, [str(d) for d in result.diagnostics]
    return [d for d in check_nets(result.nets).diagnostics if d.code == "activation-shadowed"]


def test_a_higher_priority_activation_covering_another_is_a_warning_with_a_witness(
        rules: Path) -> None:
    (d,) = shadowing(rules, 'next_element.kind == "crosswalk" and next_element.distance <= 4.0')
    assert (d.severity, d.net) == ("warning", "zone")
    assert "'crosswalk' holds on every report that starts 'zone'" in d.message
    assert d.notes[0].startswith("crosswalk: activate on next_element when")
    assert "next_element.kind = 'crosswalk'" in d.notes[-1]


def test_a_partial_overlap_is_reported_without_claiming_cover(rules: Path) -> None:
    (d,) = shadowing(rules, 'next_element.kind == "crosswalk" and next_element.distance < 50.0')
    assert "holds on every report" not in d.message


def test_activations_on_different_kinds_never_shadow(rules: Path) -> None:
    assert shadowing(rules, 'next_element.kind == "school_zone"') == []
# ------------------------------------------------------------------ codes as a type


def test_the_code_type_lists_exactly_the_codes_that_have_a_text() -> None:
    from typing import get_args

    from rulecore.messages import MESSAGES, Code

    codes = get_args(Code)
    assert len(codes) == len(set(codes))
    assert set(codes) == set(MESSAGES)


def test_mypy_refuses_a_misspelt_diagnostic_code(tmp_path: Path) -> None:
    import os

    source = tmp_path / "caller.py"
    source.write_text("from rulecore.messages import make\n"
                      "ok = make('unknown-event', None, name='x', hint='')\n"
                      "bad = make('unknwon-event', None, name='x', hint='')\n", encoding="utf-8")
    mypy = Path(sys.executable).parent / "mypy"
    out = subprocess.run([str(mypy), "--strict", "--cache-dir=/dev/null", "--no-incremental",
                          str(source)], capture_output=True, text=True, timeout=300,
                         check=False, cwd=ROOT, env={**os.environ, "MYPYPATH": str(ROOT)})
    assert out.returncode == 1, out.stdout + out.stderr
    errors = [line for line in out.stdout.splitlines() if ": error:" in line]
    assert len(errors) == 1 and "caller.py:3:" in errors[0], out.stdout


def test_a_code_computed_at_run_time_is_checked_against_the_texts() -> None:
    from rulecore.messages import known

    assert known("deadlock") == "deadlock"
    with pytest.raises(KeyError):
        known("deadlok")
