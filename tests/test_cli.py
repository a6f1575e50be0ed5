"""The command line as a whole: what it writes does not depend on the working folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from rulelang.cli.main import main

REPO = Path(__file__).resolve().parent.parent


def _run(capsys: pytest.CaptureFixture[str], cwd: Path, monkeypatch: pytest.MonkeyPatch,
         *argv: str) -> tuple[int, str]:
    monkeypatch.chdir(cwd)
    code = main(list(argv))
    return code, capsys.readouterr().out


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_compile_check_and_deploy_write_the_same_bytes_from_any_working_folder(
        tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    elsewhere = tmp_path / "somewhere" / "else"
    elsewhere.mkdir(parents=True)
    # from the repository with relative paths, and from another folder with absolute ones
    runs = {"repo": (REPO, "rules", str(tmp_path / "a")),
            "elsewhere": (elsewhere, str(REPO / "rules"), str(tmp_path / "b"))}
    outputs: dict[str, dict[str, object]] = {}
    for name, (cwd, rules, out) in runs.items():
        code, _ = _run(capsys, cwd, monkeypatch, "compile", rules, "-o", out, "-q")
        assert code == 0
        code, _ = _run(capsys, cwd, monkeypatch, "compile", rules, "--check",
                       str(REPO / "generated_nets"), "-q")
        assert code == 0, f"compile --check from {cwd} calls the shipped nets stale"
        checks = {fmt: _run(capsys, cwd, monkeypatch, "check", rules, out, "--format", fmt)
                  for fmt in ("json", "sarif")}
        assert all(code == 0 for code, _ in checks.values())
        target = tmp_path / f"car-{name}"
        code, _ = _run(capsys, cwd, monkeypatch, "deploy", out, str(target))
        assert code == 0
        version = json.loads((target / "current" / "bundle.json").read_text())["version"]
        outputs[name] = {"nets": _files(Path(out)), "json": checks["json"][1],
                         "sarif": checks["sarif"][1], "version": version}
    repo, other = outputs["repo"], outputs["elsewhere"]
    assert repo["nets"] == other["nets"] == _files(REPO / "generated_nets")
    assert repo["json"] == other["json"]
    assert repo["sarif"] == other["sarif"]
    assert repo["version"] == other["version"]
    sarif = json.loads(str(repo["sarif"]))
    assert sarif["runs"][0]["originalUriBaseIds"]["SRCROOT"]["uri"] == REPO.as_uri() + "/"


def test_check_refuses_a_compiled_folder_whose_manifest_the_dispatcher_could_not_read(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import shutil
    nets = tmp_path / "nets"
    shutil.copytree(REPO / "generated_nets", nets)
    assert main(["check", str(nets)]) == 0
    capsys.readouterr()
    (nets / "manifest.json").write_text("{not json")
    assert main(["check", str(nets)]) == 1
    out = capsys.readouterr().out
    assert f"{nets / 'manifest.json'}:1:1: error[manifest-unreadable]" in out
    assert "Traceback" not in out
