"""The one error hierarchy (rulecore/errors.py): every error class of the product derives from
it, no two share a name, and the command line maps them once with their exit codes."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from rulecore.errors import INPUT_ERRORS, USAGE_OR_IO, DiagnosticError, RulelangError
from rulecore.messages import make

ROOT = Path(__file__).resolve().parent.parent
PRODUCT = ("rulecore", "rulelang", "dispatcher")


def error_classes() -> dict[str, list[str]]:
    """Public classes of the product whose bases name an exception (`...Error`, `Exception`,
    `Refused`, ...): class name -> the modules that define one of that name."""
    found: dict[str, list[str]] = {}
    for package in PRODUCT:
        for path in sorted((ROOT / package).rglob("*.py")):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if (isinstance(node, ast.ClassDef) and not node.name.startswith("_")
                        and any(ast.unparse(b).endswith(("Error", "Exception", "Refused",
                                                         "Interrupted", "Missing"))
                                for b in node.bases)):
                    found.setdefault(node.name, []).append(module)
    return found


def test_every_error_class_of_the_product_derives_from_the_one_base() -> None:
    import importlib

    classes = error_classes()
    assert len(classes) >= 20
    for name, modules in classes.items():
        for module in modules:
            cls = getattr(importlib.import_module(module), name)
            assert issubclass(cls, RulelangError), f"{module}.{name}"


def test_no_two_error_classes_share_a_name() -> None:
    assert {n: m for n, m in error_classes().items() if len(m) > 1} == {}


def cli(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(Path(sys.executable).parent / "rulelang"), *argv], cwd=cwd,
                          capture_output=True, text=True, timeout=120, check=False)


def test_a_replay_of_something_that_is_no_log_is_a_usage_error_without_a_traceback(
        tmp_path: Path) -> None:
    folder = tmp_path / "not_a_log"
    folder.mkdir()
    out = cli("replay", str(folder), cwd=tmp_path)
    assert out.returncode == USAGE_OR_IO, out.stderr
    assert out.stderr.startswith("rulelang replay: error: ")
    assert "Traceback" not in out.stderr


def test_an_unreadable_run_for_the_timeline_is_an_input_error(tmp_path: Path) -> None:
    trace = tmp_path / "trace.jsonl"
    trace.write_text("{not json\n", encoding="utf-8")
    out = cli("timeline", str(trace), "-o", str(tmp_path / "t.png"), cwd=tmp_path)
    assert out.returncode == INPUT_ERRORS, out.stderr
    assert out.stderr.startswith("rulelang timeline: error: ")
    assert "not a JSON record" in out.stderr and "Traceback" not in out.stderr


def test_an_error_that_is_a_diagnostic_is_reported_as_the_diagnostic(
        capsys: pytest.CaptureFixture[str]) -> None:
    import argparse

    from rulelang.cli import errors

    class BadWorld(DiagnosticError):
        pass

    d = make("io-error", None, path="worlds/x", message="no such file or folder")
    code = errors.report(argparse.Namespace(command="drive"), BadWorld(d))
    assert code == INPUT_ERRORS
    err = capsys.readouterr().err
    assert err.startswith("worlds/x") and "io-error" in err and "rulelang drive" not in err
