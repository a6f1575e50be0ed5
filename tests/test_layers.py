"""The layer contracts of `.importlinter`, checked by import-linter in every test run."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PRODUCT = ("rulecore", "rulelang", "dispatcher")


def product_modules() -> list[str]:
    """Every module of the product, by dotted name (packages included)."""
    names = []
    for package in PRODUCT:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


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


def test_a_planted_import_circle_breaks_the_contracts(tmp_path: Path) -> None:
    """The no-circles contract can fail: the expression stage importing the executive
    (which imports it) is refused."""
    import shutil
    for package in PRODUCT:
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "static", "templates"))
    engine = tmp_path / "dispatcher" / "engine" / "expr.py"
    engine.write_text(engine.read_text(encoding="utf-8")
                      + "\nimport dispatcher.engine.executive  # planted\n", encoding="utf-8")
    lint = Path(sys.executable).parent / "lint-imports"
    result = subprocess.run([str(lint), "--config", str(ROOT / ".importlinter"), "--no-cache"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
                            env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path)})
    assert result.returncode != 0
    assert "No cycles are allowed in dispatcher.engine" in result.stdout, result.stdout


def test_the_tools_replay_and_deploy_load_without_rclpy() -> None:
    """At run time too: the simulated car, replay, deploy and the log load without rclpy."""
    code = ("import sys, dispatcher.car.simcar, dispatcher.log.replay, dispatcher.deploy.bundle, "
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
            "import dispatcher.ros.node, dispatcher.ros.client, dispatcher.car.simcar\n"
            "assert (dict(os.environ), list(sys.path)) == before, 'import changed the process'\n"
            "print('clean')\n")
    out = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "clean", out.stdout + out.stderr


# One interpreter imports each module first, the product's modules forgotten before each one:
# an import circle that only works in one order (a module reached first through the other end
# of the circle finds it partially initialised) fails here. One process, not one per module:
# the ROS wheels re-execute every interpreter at start, 130 of them would take a minute.
IMPORT_EACH = """
import importlib, sys, traceback
failed = []
for name in sys.argv[1:]:
    for loaded in [m for m in sys.modules if m.split('.')[0] in {product}]:
        del sys.modules[loaded]
    try:
        importlib.import_module(name)
    except Exception:
        failed.append(name + ': ' + traceback.format_exc().strip().splitlines()[-1])
print('\\n'.join(failed))
"""


def test_every_module_of_the_product_imports_on_its_own() -> None:
    modules = product_modules()
    assert "dispatcher.ros.resume" in modules and len(modules) > 100
    out = subprocess.run([sys.executable, "-c", IMPORT_EACH.format(product=set(PRODUCT)),
                          *modules], check=False, capture_output=True, text=True, timeout=300,
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "", out.stdout


def test_a_module_that_imports_only_in_one_order_is_found(tmp_path: Path) -> None:
    """The check above can fail: two modules importing a name from each other."""
    pkg = tmp_path / "rulecore"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("", encoding="utf-8")
    (pkg / "a.py").write_text("from rulecore.b import B\nA = 1\n", encoding="utf-8")
    (pkg / "b.py").write_text("from rulecore.a import A\nB = 2\n", encoding="utf-8")
    out = subprocess.run([sys.executable, "-c", IMPORT_EACH.format(product=set(PRODUCT)),
                          "rulecore.a", "rulecore.b"], check=False, capture_output=True,
                         text=True, timeout=60, cwd=tmp_path,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(tmp_path)})
    assert "rulecore.a: ImportError" in out.stdout, out.stdout + out.stderr
    assert "rulecore.b: ImportError" in out.stdout


# ------------------------------------------------------------------ no private reach-ins


def private_names(tree: ast.AST) -> set[str]:
    """The private names a module defines: functions, classes, module variables and the
    attributes its classes set on `self`/`cls`."""
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) \
                and node.value.id in ("self", "cls"):
            names.add(node.attr)
        elif isinstance(node, ast.Assign | ast.AnnAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names.update(t.id for t in targets if isinstance(t, ast.Name))
    return {n for n in names if n.startswith("_") and not n.startswith("__")}


def reach_ins(sources: dict[str, str]) -> list[str]:
    """`x._name` (a read or a write) where `x` is not `self`/`cls` and `_name` is private to
    another module of `sources` (path -> text): one module reaching into another's state.
    Privates of libraries (lxml's `etree._Element`, the public name of its element type)
    are not the product's to keep."""
    trees = {path: ast.parse(text) for path, text in sources.items()}
    own = {path: private_names(tree) for path, tree in trees.items()}
    everyone = set().union(*own.values())
    found = []
    for path, tree in trees.items():
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and node.attr in everyone
                    and node.attr not in own[path]
                    and not (isinstance(node.value, ast.Name)
                             and node.value.id in ("self", "cls"))):
                found.append(f"{path}:{node.lineno}: {ast.unparse(node)}")
    return found


def test_no_module_reads_or_writes_another_modules_private_attribute() -> None:
    sources = {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8")
               for folder in (*PRODUCT, "tests", "benchmarks")
               for p in sorted((ROOT / folder).rglob("*.py"))}
    assert len(sources) > 150
    assert reach_ins(sources) == []


def test_a_reach_into_another_modules_private_state_is_found() -> None:
    node = ("class Node:\n    def __init__(self):\n        self._queue = []\n"
            "    def _step(self):\n        self._queue.clear()\n")
    part = ("def on_run(disp):\n    disp._queue.append(1)\n    disp._step()\n"
            "    disp.public()\n    etree._Element\n")
    assert sorted(reach_ins({"node.py": node, "part.py": part})) == [
        "part.py:2: disp._queue", "part.py:3: disp._step"]


# ------------------------------------------------------------------ signal handlers


def raising_signal_handlers(sources: dict[str, str]) -> list[str]:
    """Signal handlers (`signal.signal(SIG, handler)`: a function of the module, or `self`
    — its class's `__call__`) that raise: Python runs a handler between any two bytecodes,
    so its exception would cut whatever runs then (dispatcher/ros/process.py says why)."""
    found = []
    for path, text in sources.items():
        tree = ast.parse(text)
        functions = {n.name: n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        classes = [n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)]
        for call in ast.walk(tree):
            if not (isinstance(call, ast.Call) and ast.unparse(call.func) == "signal.signal"
                    and len(call.args) == 2):
                continue
            handler = call.args[1]
            bodies: list[ast.AST] = []
            if isinstance(handler, ast.Name) and handler.id in functions:
                bodies.append(functions[handler.id])
            elif isinstance(handler, ast.Name) and handler.id == "self":
                bodies += [f for c in classes if any(m is call for m in ast.walk(c))
                           for f in c.body
                           if isinstance(f, ast.FunctionDef) and f.name == "__call__"]
            if any(isinstance(n, ast.Raise) for body in bodies for n in ast.walk(body)):
                found.append(f"{path}:{call.lineno}: {ast.unparse(handler)}")
    return found


def test_no_signal_handler_of_the_product_raises() -> None:
    sources = {str(p.relative_to(ROOT)): p.read_text(encoding="utf-8")
               for folder in PRODUCT for p in sorted((ROOT / folder).rglob("*.py"))}
    assert any("signal.signal(signal.SIGTERM, self)" in t for t in sources.values())
    assert raising_signal_handlers(sources) == []


def test_a_signal_handler_that_raises_is_found() -> None:
    bridge = ("import signal\nclass Stopped(Exception): ...\n"
              "def _interrupt(signum, frame):\n    raise Stopped\n"
              "def main():\n    signal.signal(signal.SIGINT, _interrupt)\n")
    flag = ("import signal\nclass Stop:\n    def __call__(self, s, f):\n        self.s = s\n"
            "    def install(self):\n        signal.signal(signal.SIGINT, self)\n")
    assert raising_signal_handlers({"bridge.py": bridge, "flag.py": flag}) == [
        "bridge.py:6: _interrupt"]


# ------------------------------------------------------------------ the architecture page


def unnamed_modules(doc: str, modules: list[Path]) -> list[str]:
    """The modules whose file name (`stem.py`) the page never mentions."""
    import re

    return [str(m) for m in modules
            if not re.search(r"(?<![\w.])" + re.escape(m.name) + r"(?![\w])", doc)]


def test_docs_architecture_names_every_module_of_the_product() -> None:
    modules = [p.relative_to(ROOT) for package in PRODUCT
               for p in sorted((ROOT / package).rglob("*.py")) if p.name != "__init__.py"]
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert unnamed_modules(doc, modules) == []


def test_a_module_the_architecture_page_omits_is_found() -> None:
    doc = "  engine/   expr.py -> program.py; sumo/ world.py -> loop (the processes)\n"
    modules = [Path(p) for p in ("a/expr.py", "a/program.py", "s/world.py", "s/loop.py",
                                 "a/fastspace.py", "a/space.py", "c/processes.py")]
    assert unnamed_modules(doc, modules) == ["s/loop.py", "a/fastspace.py", "a/space.py",
                                             "c/processes.py"]
