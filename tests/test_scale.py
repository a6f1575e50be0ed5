"""A rulebook of hundreds of behaviours: a command line that answers at once, nets every tool
opens at any size, a benchmark rulebook that is healthy. (Times are measured in
benchmarks/bench_scale.py; these tests assert what makes them small.)"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rulelang.cli.main import COMMANDS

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
