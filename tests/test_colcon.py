"""The repository in a ROS 2 workspace: `colcon list` finds both packages, `colcon build` (the
venv's ROS wheels as underlay) installs lib/rulelang/<executable>, share/rulelang (package.xml,
launch files) and rulelang_msgs, and the installed dispatcher runs in a namespace from the
workspace's setup.bash. The launch files cannot run here (no launch/launch_ros wheels): they
are parsed, and what they name — package, executables, parameters — is checked against the
installed package and the node's parameter table."""

from __future__ import annotations

import ast
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from conftest import MEASURED, ROOT, ros_child_env, wait_for

from dispatcher.ros import params as ros_params

VENV = Path(sys.prefix)
# The workspace build costs ~48 s of CPU (nearly all of it compiling rulelang_msgs'
# typesupports); several minutes of wall time when the machine is shared, which the default
# per-test timeout would cut. It reports its time at the end of the run (conftest MEASURED).
pytestmark = pytest.mark.timeout(1200)
LAUNCH = ROOT / "ros" / "rulelang" / "launch"


def workspace_env() -> dict[str, str]:
    """A shell with the venv activated as docs/ros2.md says: its bin first on PATH, and the
    venv as the ament and CMake prefix (the ROS 2 wheels are the underlay)."""
    child = ros_child_env()
    # A user's shell: nothing of this test process's environment (the ROS wheels' bootstrap
    # marker, library paths) leaks in, only the DDS settings of the test session.
    env = {k: child[k] for k in ("HOME", "ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE",
                                 "PYTHONUNBUFFERED") if k in child}
    env.update(VIRTUAL_ENV=str(VENV), PATH=f"{VENV / 'bin'}:/usr/bin:/bin",
               AMENT_PREFIX_PATH=str(VENV), CMAKE_PREFIX_PATH=str(VENV))
    return env


@pytest.fixture(scope="module")
def workspace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    ws = tmp_path_factory.mktemp("ws")
    (ws / "src").mkdir()
    (ws / "src" / "rulelang").symlink_to(ROOT)  # as a clone into src/ would be
    cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall0 = time.monotonic()
    out = subprocess.run([str(VENV / "bin" / "colcon"), "build"], cwd=ws, env=workspace_env(),
                         capture_output=True, text=True, timeout=900, check=False)
    wall = time.monotonic() - wall0
    cpu1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    cpu = cpu1.ru_utime - cpu0.ru_utime + cpu1.ru_stime - cpu0.ru_stime
    packages = ", ".join(f"{name} {took}" for name, took in
                         re.findall(r"Finished <<< (\S+) \[([^\]]+)\]", out.stdout))
    load = os.getloadavg()[0]
    MEASURED.append(f"colcon build of the workspace: {wall:.1f} s wall, {cpu:.1f} s CPU on "
                    f"{os.cpu_count()} cores at load {load:.1f} ({packages})")
    return ws


@pytest.mark.ros
def test_colcon_list_finds_the_ament_python_package_and_the_message_package(tmp_path):
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "rulelang").symlink_to(ROOT)
    out = subprocess.run([str(VENV / "bin" / "colcon"), "list"], cwd=tmp_path,
                         env=workspace_env(), capture_output=True, text=True, timeout=120,
                         check=True)
    found = {line.split("\t")[0]: line.split("\t")[-1] for line in out.stdout.splitlines()}
    assert found == {"rulelang": "(ros.ament_python)", "rulelang_msgs": "(ros.ament_cmake)"}


@pytest.mark.ros
def test_colcon_build_installs_the_executables_launch_files_and_messages(workspace):
    install = workspace / "install"
    for exe in ("rulelang-dispatcher", "rulelang-simcar", "rulelang"):
        assert os.access(install / "rulelang" / "lib" / "rulelang" / exe, os.X_OK), exe
    share = install / "rulelang" / "share"
    assert (share / "rulelang" / "package.xml").is_file()
    assert (share / "ament_index" / "resource_index" / "packages" / "rulelang").is_file()
    assert {p.name for p in (share / "rulelang" / "launch").iterdir()} == \
        {p.name for p in LAUNCH.glob("*.launch.py")}
    assert (install / "rulelang_msgs" / "share" / "rulelang_msgs" / "msg"
            / "NetStatus.msg").is_file()
    # Nothing was built into the source tree (colcon keeps build/ and install/ in the workspace).
    assert {p.name for p in (ROOT / "ros" / "rulelang").iterdir()} <= {
        "package.xml", "setup.py", "setup.cfg", "resource", "launch", "__pycache__"}


def sourced(workspace: Path, command: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", "-c", f"source install/setup.bash && {command}"],
                          cwd=workspace, env=workspace_env(), capture_output=True, text=True,
                          timeout=120, check=False)


@pytest.mark.ros
def test_the_installed_dispatcher_runs_from_the_workspace_in_a_namespace(workspace):
    where = sourced(workspace, "python -c 'import os, dispatcher, rulelang_msgs; "
                               "print(dispatcher.__file__); print(os.environ[\"AMENT_PREFIX_PATH\"])'")
    assert where.returncode == 0, where.stderr
    dispatcher_file, prefixes = where.stdout.split()
    assert dispatcher_file.startswith(str(workspace / "install" / "rulelang"))
    # The workspace's message package is in the ament index. (In the venv `make setup` made,
    # its .pth puts the same package built by scripts/build_msgs.sh first on sys.path.)
    assert str(workspace / "install" / "rulelang_msgs") in prefixes.split(":")
    exe = workspace / "install" / "rulelang" / "lib" / "rulelang" / "rulelang-dispatcher"
    log = workspace / "run.out"
    with open(log, "w") as out:
        proc = subprocess.Popen(
            ["bash", "-c", f"source install/setup.bash && exec {exe} --ros-args "
             f"-p nets:={ROOT / 'generated_nets'} -p log:=none -p insecure_dev_mode:=true "
             "-r __ns:=/ws_car"],
            cwd=workspace, env=workspace_env(), stdout=out, stderr=subprocess.STDOUT,
            start_new_session=True)
    try:
        assert wait_for(lambda: "running bundle" in log.read_text() or proc.poll() is not None,
                        60), log.read_text()
        assert "[ws_car.rulelang_dispatcher]" in log.read_text()
    finally:
        proc.send_signal(2)
        assert proc.wait(30) == 0, log.read_text()


# --------------------------------------------------------------------------- launch files


def launch_constants(path: Path) -> dict[str, Any]:
    """The module-level constants of a launch file (it parses; launch is not installed)."""
    tree = ast.parse(path.read_text(), str(path))
    out: dict[str, Any] = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and \
                isinstance(node.targets[0], ast.Name):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description"
               for n in tree.body), path
    return out


def test_the_launch_files_parse_and_name_the_package_its_executables_and_parameters():
    disp = launch_constants(LAUNCH / "dispatcher.launch.py")
    simcar = launch_constants(LAUNCH / "dispatcher_simcar.launch.py")
    scripts = {line.split("=")[0].strip() for line in
               (ROOT / "pyproject.toml").read_text().split("[project.scripts]")[1]
               .split("\n\n")[0].splitlines()[1:] if "=" in line}
    assert disp["PACKAGE"] == simcar["PACKAGE"] == "rulelang"
    assert "<name>rulelang</name>" in (ROOT / "ros" / "rulelang" / "package.xml").read_text()
    assert {disp["EXECUTABLE"], simcar["SIMCAR"]} <= scripts
    names = {s.name for s in ros_params.SPECS} | {"use_sim_time"}
    assert set(disp["ARGUMENTS"]) <= names, set(disp["ARGUMENTS"]) - names
    defaults = {s.name: s.default for s in ros_params.SPECS}
    types = {s.name: {4: "str", 3: "float", 1: "bool"}.get(s.type) for s in ros_params.SPECS}
    types["use_sim_time"] = "bool"
    for name, (default, type_, _) in disp["ARGUMENTS"].items():
        assert type_ == types[name], name  # the launch file passes the declared type
        if name in defaults and defaults[name] is not None:
            want = defaults[name]
            assert (str(want).lower() if isinstance(want, bool) else str(want)) == default, name


def test_docs_ros2_md_has_the_parameter_table_of_the_node():
    assert ros_params.table() in (ROOT / "docs" / "ros2.md").read_text()
