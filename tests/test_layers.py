"""The layer contracts of `.importlinter`, checked by import-linter in every test run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_every_layer_contract_is_kept() -> None:
    lint = Path(sys.executable).parent / "lint-imports"
    result = subprocess.run([str(lint), "--config", str(ROOT / ".importlinter"), "--no-cache"],
                            cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "0 broken" in result.stdout


def test_a_planted_rclpy_import_in_the_engine_breaks_the_contracts(tmp_path: Path) -> None:
    """The contracts can fail: the same tree with one forbidden import is refused."""
    import shutil
    for package in ("rulecore", "rulelang", "dispatcher"):
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "static", "templates"))
    engine = tmp_path / "dispatcher" / "engine" / "expr.py"
    engine.write_text(engine.read_text(encoding="utf-8") + "\nimport rclpy  # planted\n",
                      encoding="utf-8")
    lint = Path(sys.executable).parent / "lint-imports"
    result = subprocess.run([str(lint), "--config", str(ROOT / ".importlinter"), "--no-cache"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
                            env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path)})
    assert result.returncode != 0
    assert "dispatcher.engine.expr -> rclpy" in result.stdout


def test_the_tools_replay_and_deploy_load_without_rclpy() -> None:
    """At run time too: the simulated car, replay, deploy and the log load without rclpy."""
    code = ("import sys, dispatcher.ros.simcar, dispatcher.log.replay, dispatcher.deploy.bundle, "
            "dispatcher.ros.convert, dispatcher.log.mcaplog, rulelang.cli.deploy, "
            "rulelang.cli.replay; print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True,
                         text=True, timeout=60)
    assert out.stdout.strip() == "False", out.stderr


def test_importing_the_ros_modules_changes_nothing_and_never_re_executes() -> None:
    """`dispatcher.ros.env.activate` (which may re-execute the process) runs only when an
    entry point or client starts (`require_messages`), not at import."""
    code = ("import os, sys\n"
            "import dispatcher.ros.env as env\n"
            "def refuse(*args):\n"
            "    print('activate called at import'); sys.exit(3)\n"
            "env.activate = refuse\n"
            "before = (dict(os.environ), list(sys.path))\n"
            "import dispatcher.ros.node, dispatcher.ros.client, dispatcher.ros.simcar\n"
            "assert (dict(os.environ), list(sys.path)) == before, 'import changed the process'\n"
            "print('clean')\n")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "clean", out.stdout + out.stderr
