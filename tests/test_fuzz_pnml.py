"""Hostile PNML against both readers: the dispatcher's loader and the checker's net reading.

Every file here is rejected with a clear error (a `PnmlError` code, a loader or checker
diagnostic naming the file) and never with another exception; the other nets of the bundle
still load; the big and nasty ones are read in a child process whose time and peak memory
are bounded (bounds against hangs and blow-ups, not speed claims: speed is in benchmarks/).
"""

from __future__ import annotations

import hashlib
import http.server
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, ClassVar

import pytest
from hypothesis import HealthCheck, currently_in_test_context, event, given, settings
from hypothesis import strategies as st
from lxml import etree

from dispatcher.deploy.bundle import load_for_dispatch
from dispatcher.deploy.loader import Bundle, load_bundle
from dispatcher.engine.executive import Engine, ParamError
from dispatcher.engine.program import ProgramError, prepare
from dispatcher.sim.scenario import Simulation, load_scenario
from rulecore.netmodel import Net
from rulecore.pnml import MAX_BYTES, PNML_NS, PnmlError, read_pnml
from rulelang.analysis.checker import check_nets
from rulelang.cli.check import load as checker_load
from rulelang.cli.main import main as cli_main

ROOT = Path(__file__).resolve().parent.parent
NETS = ROOT / "generated_nets"
SHIPPED = {p.stem: p.read_bytes() for p in sorted(NETS.glob("*.pnml"))}
MANIFEST = json.loads((NETS / "manifest.json").read_text())
EXAMPLES = int(os.environ.get("RULELANG_FUZZ_EXAMPLES", "100"))
FUZZ = settings(max_examples=EXAMPLES, deadline=10_000, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
# Bounds for one hostile file through one reader (the real nets take milliseconds and ~60 MB).
SECONDS_BOUND = 10.0
MEMORY_BOUND_MB = 200
P = f"{{{PNML_NS}}}"
VICTIM = "crosswalk"  # the net whose file the tests replace; "start" stays good beside it


# --------------------------------------------------------------------------- helpers


def write_bundle(directory: Path, files: dict[str, bytes]) -> Path:
    """A nets folder whose manifest lists `files` with *their* hashes: whoever can write the
    folder can rewrite the manifest too, so a hash mismatch is not the only defence."""
    directory.mkdir(parents=True, exist_ok=True)
    entries = []
    for name, data in files.items():
        (directory / f"{name}.pnml").write_bytes(data)
        kind = next(e["kind"] for e in MANIFEST["nets"] if e["name"] == name)
        entries.append({"name": name, "file": f"{name}.pnml", "kind": kind,
                        "sha256": hashlib.sha256(data).hexdigest()})
    manifest = {**MANIFEST, "nets": entries, "start": ["start"]}
    (directory / "manifest.json").write_text(json.dumps(manifest))
    return directory


def hostile_bundle(directory: Path, data: bytes) -> Path:
    return write_bundle(directory, {VICTIM: data, "start": SHIPPED["start"]})


def loader_rejects(bundle: Bundle) -> str:
    """The victim is rejected with one error naming its file; the good net still loads."""
    assert "start" in bundle.programs, bundle.diagnostics
    assert VICTIM not in bundle.programs
    errors = [d for d in bundle.errors if d.code in ("net-rejected", "net-hash-mismatch")]
    assert len(errors) == 1, bundle.diagnostics
    assert errors[0].file == f"{VICTIM}.pnml"
    return errors[0].message


def checker_rejects(path: Path) -> str:
    loaded = checker_load([path])
    assert not loaded.nets
    (diag,) = loaded.diagnostics
    assert diag.code == "unreadable-net" and diag.location.startswith(str(path)), diag
    return diag.message


def _event(text: str) -> None:
    if currently_in_test_context():  # for --hypothesis-show-statistics
        event(text)


def outcome(data: bytes) -> list[Net] | PnmlError:
    """What the shared reader makes of `data`: nets or a PnmlError, nothing else."""
    try:
        nets = read_pnml(data)
    except PnmlError as exc:
        assert exc.code and exc.message and str(exc)
        _event(f"rejected: {exc.code}")
        return exc
    _event("accepted")
    return nets


def exercise(nets: list[Net]) -> None:
    """A net that the reader accepted must be harmless further on: the checker analyses it
    and the engine prepares and runs it (or rejects it with ProgramError) without crashing."""
    check_nets(nets)
    for net in nets:
        try:
            prog = prepare(net)
        except ProgramError:
            continue
        t = [0.0]
        try:
            engine = Engine([prog], clock=lambda t=t: t[0])  # type: ignore[misc]
        except ParamError:
            # The engine's other typed refusal (Engine.swap): a parameter default that makes
            # a duration zero or less. The dispatcher reports such a bundle as not runnable.
            continue
        engine.request_run(net.name, args={"element": {"id": 1, "kind": "stop", "distance": 1.0,
                                                       "position": {"x": 0.0, "y": 0.0}}})
        for step in range(1, 6):
            t[0] = step * 0.5
            engine.advance()
            for topic in list(engine.subscriptions()):
                engine.on_message(topic, {"data": True, "kind": "stop", "id": 1,
                                          "distance": 1.0, "color": "red"})


# --------------------------------------------------------------------------- property tests


@FUZZ
@given(st.sampled_from(sorted(SHIPPED)), st.floats(0.0, 1.0))
def test_every_truncation_of_a_shipped_net_is_rejected_by_the_reader(name: str,
                                                                     where: float) -> None:
    data = SHIPPED[name]
    cut = int(where * (len(data.rstrip()) - 1))  # at least the last '>' is gone
    result = outcome(data[:cut])
    assert isinstance(result, PnmlError)
    assert result.code in ("pnml-xml", "pnml-grammar"), result


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("hostile")


@settings(FUZZ, max_examples=max(10, EXAMPLES // 4))
@given(st.floats(0.0, 1.0))
def test_a_truncated_net_is_rejected_by_the_loader_and_the_checker_and_the_rest_loads(
        scratch: Path, where: float) -> None:
    data = SHIPPED[VICTIM]
    cut = data[:int(where * (len(data.rstrip()) - 1))]
    directory = hostile_bundle(scratch / "truncated", cut)
    loader_rejects(load_bundle(directory))
    checker_rejects(directory / f"{VICTIM}.pnml")


VALUES = re.compile(rb'"([^"]*)"|>([^<]+)<')
ALNUM = b"abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-"


@st.composite
def byte_mutation(draw: st.DrawFn) -> bytes:
    """Mostly mutations that keep the XML well-formed (a letter or digit changed, whole
    lines deleted or repeated), so the later stages get exercised too; sometimes raw bytes."""
    lines = SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))].splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 6))):
        i = draw(st.integers(0, len(lines) - 1))
        kind = draw(st.sampled_from(["alnum"] * 6 + ["delete", "dup", "raw"]))
        line = bytearray(lines[i])
        # Letters and digits inside attribute values and texts: the XML stays well-formed.
        spots = [k for m in VALUES.finditer(bytes(line))
                 for g in (1 if m.group(1) is not None else 2,)
                 for k in range(m.start(g), m.end(g)) if line[k] in ALNUM]
        if kind == "alnum" and spots:
            line[draw(st.sampled_from(spots))] = draw(st.sampled_from(ALNUM))
            lines[i] = bytes(line)
        elif kind == "delete" and len(lines) > 1:
            del lines[i:i + draw(st.integers(1, 3))]
        elif kind == "dup":
            lines[i:i] = lines[i:i + draw(st.integers(1, 4))]
        elif kind == "raw":
            k = draw(st.integers(0, len(line)))
            line[k:k] = draw(st.sampled_from([b"<", b">", b"&", b"\"", b"\x00", b"&amp;",
                                              b"<!--", b"]]>", b"\xff\xfe", b"<x/>", b"1"]))
            lines[i] = bytes(line)
    return b"".join(lines)


@FUZZ
@given(byte_mutation())
def test_byte_mutations_give_a_pnml_error_or_a_net_that_is_harmless_further_on(
        data: bytes) -> None:
    result = outcome(data)
    if not isinstance(result, PnmlError):
        exercise(result)


def _elements(root: etree._Element) -> list[etree._Element]:
    return [e for e in root.iter() if isinstance(e.tag, str)]


@st.composite
def tree_mutation(draw: st.DrawFn) -> bytes:
    """Mutations of the XML tree: ids that collide, arcs to nowhere, deleted, duplicated and
    moved elements, attributes and texts replaced by junk."""
    root = etree.fromstring(SHIPPED[draw(st.sampled_from(sorted(SHIPPED)))])
    text = st.text(st.characters(codec="utf-8", categories=("L", "N", "P", "S", "Zs")),
                   max_size=12)
    junk = st.one_of(text, st.sampled_from(["", "0", "1", "2", "-1", "true",
                                                            "9" * 40, "nan", "inf", "END"]))
    for _ in range(draw(st.integers(1, 4))):
        elements = _elements(root)
        ids = [e.get("id") or "" for e in elements if e.get("id")] or ["x"]
        if len(elements) < 2:
            break
        el = draw(st.sampled_from(elements[1:]))
        parent = el.getparent()
        kind = draw(st.sampled_from(["delete", "duplicate", "collide", "retarget", "attr",
                                     "text", "move"]))
        if kind == "delete" and parent is not None:
            parent.remove(el)
        elif kind == "duplicate" and parent is not None:
            parent.insert(parent.index(el), etree.fromstring(etree.tostring(el)))
        elif kind == "collide" and el.get("id"):
            el.set("id", draw(st.sampled_from(ids)))
        elif kind == "retarget" and el.get("source"):
            attr = draw(st.sampled_from(["source", "target"]))
            el.set(attr, draw(st.one_of(st.sampled_from(ids), junk)))
        elif kind == "attr" and el.attrib:
            attr = draw(st.sampled_from(sorted(el.attrib)))
            el.set(attr, draw(junk))
        elif kind == "text":
            el.text = draw(junk)
        elif kind == "move" and parent is not None:
            target = draw(st.sampled_from(elements))
            if el not in target.iterancestors() and target is not el:
                target.append(el)
    return bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))


@FUZZ
@given(tree_mutation())
def test_tree_mutations_give_a_pnml_error_or_a_net_that_is_harmless_further_on(
        data: bytes) -> None:
    result = outcome(data)
    if not isinstance(result, PnmlError):
        exercise(result)


# --------------------------------------------------------------------------- hand-made files


def _tree(name: str, change: Callable[[etree._Element], None]) -> bytes:
    root = etree.fromstring(SHIPPED[name])
    change(root)
    return bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))


def _set_id(kind: str, other: str) -> Callable[[etree._Element], None]:
    def change(root: etree._Element) -> None:
        second = root.findall(f".//{P}{kind}")[1]
        second.set("id", root.findall(f".//{P}{other}")[0].get("id", ""))
    return change


def _arc(attr: str, value: Callable[[etree._Element], str]) -> Callable[[etree._Element], None]:
    def change(root: etree._Element) -> None:
        root.findall(f".//{P}arc")[0].set(attr, value(root))
    return change


def _marking(tokens: str) -> Callable[[etree._Element], None]:
    def change(root: etree._Element) -> None:
        place = root.findall(f".//{P}place")[1]
        marking = etree.Element(P + "initialMarking")
        etree.SubElement(marking, P + "text").text = tokens
        place.insert(1, marking)
    return change


def _body() -> bytes:
    return SHIPPED[VICTIM].split(b"?>", 1)[1]


def _with_doctype(doctype: bytes, name_text: bytes) -> bytes:
    return (b'<?xml version="1.0"?>\n' + doctype + b"\n" +
            _body().replace(b"<text>crosswalk</text>", b"<text>" + name_text + b"</text>", 1))


def billion_laughs() -> bytes:
    levels = b"".join(b'<!ENTITY l%d "%s">\n' % (i, (b"&l%d;" % (i - 1)) * 10)
                      for i in range(1, 10))
    return _with_doctype(b'<!DOCTYPE pnml [\n<!ENTITY l0 "lol">\n' + levels + b"]>", b"&l9;")


def utf16(data: bytes) -> bytes:
    text = data.decode("utf-8").replace('<?xml version="1.0"?>',
                                        '<?xml version="1.0" encoding="UTF-16"?>')
    return text.encode("utf-16")


SECRET = "rulelang-secret-4f1c"  # written to a file an external entity points at


def xxe(secret_file: Path) -> bytes:
    return _with_doctype(b'<!DOCTYPE pnml [<!ENTITY x SYSTEM "file://%s">]>'
                         % str(secret_file).encode(), b"&x;")


def huge_file(path: Path, megabytes: int) -> None:
    """A real-looking net followed by megabytes of places (written in chunks)."""
    head, tail = SHIPPED[VICTIM].rsplit(b"</page>", 1)
    chunk = b"".join(b'<place id="filler%d"><name><text>f</text></name></place>\n' % i
                     for i in range(20_000))
    with path.open("wb") as fh:
        fh.write(head)
        written = len(head)
        while written < megabytes * 1024 * 1024:
            fh.write(chunk)
            written += len(chunk)
        fh.write(b"</page>" + tail)


def deep_nesting() -> bytes:
    return (b"<pnml xmlns='%s'><net id='n' type='x'><page id='p'>" % PNML_NS.encode()
            + b"<page>" * 100_000 + b"</page>" * 100_000 + b"</page></net></pnml>")


# name -> (content, PnmlError codes the shared reader may give)
HOSTILE: dict[str, tuple[Callable[[Path], bytes], set[str]]] = {
    "empty": (lambda d: b"", {"pnml-xml"}),
    "binary-junk": (lambda d: bytes(range(256)) * 4000, {"pnml-xml"}),
    "truncated": (lambda d: SHIPPED[VICTIM][:len(SHIPPED[VICTIM]) // 2], {"pnml-xml"}),
    "wrong-namespace": (lambda d: SHIPPED[VICTIM].replace(PNML_NS.encode(),
                                                          b"http://example.com/pnml"),
                        {"pnml-root"}),
    "wrong-net-namespace": (lambda d: SHIPPED[VICTIM].replace(
        b"<net ", b'<net xmlns="http://example.com/other" ', 1), {"pnml-grammar", "pnml-empty"}),
    "not-pnml": (lambda d: b'<?xml version="1.0"?><html><body>hi</body></html>', {"pnml-root"}),
    "colliding-place-ids": (lambda d: _tree(VICTIM, _set_id("place", "place")),
                            {"pnml-grammar"}),
    "place-id-of-a-transition": (lambda d: _tree(VICTIM, _set_id("place", "transition")),
                                 {"pnml-grammar"}),
    "colliding-transition-ids": (lambda d: _tree(VICTIM, _set_id("transition", "transition")),
                                 {"pnml-grammar"}),
    "arc-to-nowhere": (lambda d: _tree(VICTIM, _arc("target", lambda r: "nowhere")),
                       {"pnml-grammar"}),
    "arc-from-nowhere": (lambda d: _tree(VICTIM, _arc("source", lambda r: "nowhere")),
                         {"pnml-grammar"}),
    "arc-place-to-place": (lambda d: _tree(VICTIM, _arc("target", lambda r: r.findall(
        f".//{P}place")[2].get("id", ""))), {"pnml-arc"}),
    "arc-to-the-net": (lambda d: _tree(VICTIM, _arc("target", lambda r: r.findall(
        f"{P}net")[0].get("id", ""))), {"pnml-arc"}),
    "two-tokens": (lambda d: _tree(VICTIM, _marking("2")), {"not-1-safe"}),
    "huge-marking": (lambda d: _tree(VICTIM, _marking("9" * 30)), {"not-1-safe"}),
    "marking-of-100k-digits": (lambda d: _tree(VICTIM, _marking("9" * 100_000)),
                               {"not-1-safe", "pnml-marking"}),
    "negative-marking": (lambda d: _tree(VICTIM, _marking("-1")), {"pnml-grammar"}),
    "billion-laughs": (lambda d: billion_laughs(), {"pnml-dtd"}),
    "billion-laughs-utf16": (lambda d: utf16(billion_laughs()),
                             {"pnml-dtd", "pnml-xml", "pnml-grammar"}),
    "external-entity": (lambda d: xxe(d / "secret.txt"), {"pnml-dtd"}),
    "external-entity-utf16": (lambda d: utf16(xxe(d / "secret.txt")),
                              {"pnml-dtd", "pnml-xml", "pnml-grammar"}),
    "parameter-entity": (lambda d: _with_doctype(
        b'<!DOCTYPE pnml [<!ENTITY % p SYSTEM "file://' + str(d / "secret.txt").encode()
        + b'"> %p;]>', b"x"), {"pnml-dtd"}),
    "deep-nesting": (lambda d: deep_nesting(), {"pnml-xml"}),
    "over-the-size-limit": (lambda d: SHIPPED[VICTIM] + b" " * MAX_BYTES, {"pnml-too-large"}),
}

# Runs in a child process, so that its time and peak memory are its own: both readers on one
# hostile file, as JSON on stdout.
PROBE = r"""
import json, sys, time
from pathlib import Path
from dispatcher.deploy.loader import load_bundle
from rulelang.cli.check import load
def peak_mb():
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss over fork and exec, so it would include
    # the memory of the pytest process that started this one.
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise SystemExit("no VmHWM in /proc/self/status")
directory, net_file = Path(sys.argv[1]), Path(sys.argv[2])
t = time.perf_counter()
bundle = load_bundle(directory)
loader_s = time.perf_counter() - t
t = time.perf_counter()
checked = load([net_file])
checker_s = time.perf_counter() - t
print(json.dumps({
    "loaded": sorted(bundle.programs),
    "loader": [[d.code, f"{d.location}: {d.message}"] for d in bundle.diagnostics],
    "checker": [[d.code, f"{d.location}: {d.message}"] for d in checked.diagnostics],
    "checker_nets": [n.name for n in checked.nets],
    "loader_s": loader_s, "checker_s": checker_s,
    "peak_mb": peak_mb()}))
"""


def probe(directory: Path, net_file: Path, timeout: float = 60.0) -> dict[str, Any]:
    proc = subprocess.run([sys.executable, "-c", PROBE, str(directory), str(net_file)],
                          capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          check=False)
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


@pytest.fixture
def secret(tmp_path: Path) -> Path:
    (tmp_path / "secret.txt").write_text(SECRET)
    return tmp_path


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_hostile_file_gets_its_error_from_the_shared_reader(case: str, secret: Path) -> None:
    make, codes = HOSTILE[case]
    result = outcome(make(secret))
    assert isinstance(result, PnmlError), f"{case} was accepted"
    assert result.code in codes, result
    assert SECRET not in str(result)


@pytest.mark.parametrize("case", sorted(set(HOSTILE) - {"empty", "truncated", "two-tokens"}))
def test_a_hostile_file_is_rejected_by_both_readers_within_bounded_time_and_memory(
        case: str, secret: Path) -> None:
    directory = hostile_bundle(secret / "bundle", HOSTILE[case][0](secret))
    report = probe(directory, directory / f"{VICTIM}.pnml")
    assert report["loaded"] == ["start"], report["loader"]
    (rejected,) = [m for c, m in report["loader"] if c in ("net-rejected", "net-hash-mismatch")]
    assert f"{VICTIM}.pnml" in rejected
    (finding,) = report["checker"]
    assert finding[0] == "unreadable-net" and not report["checker_nets"]
    assert SECRET not in json.dumps(report)
    assert report["loader_s"] < SECONDS_BOUND and report["checker_s"] < SECONDS_BOUND, report
    assert report["peak_mb"] < MEMORY_BOUND_MB, report


def test_a_100_mb_file_is_rejected_by_both_readers_within_bounded_memory(tmp_path: Path) -> None:
    directory = tmp_path / "bundle"
    write_bundle(directory, {"start": SHIPPED["start"]})
    victim = directory / f"{VICTIM}.pnml"
    huge_file(victim, 100)
    size = victim.stat().st_size
    assert size >= 100 * 1024 * 1024
    manifest = json.loads((directory / "manifest.json").read_text())
    digest = hashlib.sha256()
    with victim.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    manifest["nets"].append({"name": VICTIM, "file": victim.name, "kind": "behaviour",
                             "sha256": digest.hexdigest()})
    (directory / "manifest.json").write_text(json.dumps(manifest))
    report = probe(directory, victim)
    assert report["loaded"] == ["start"]
    errors = [c for c, _ in report["loader"] if c != "net-not-loaded"]
    assert errors in (["net-rejected"], ["net-hash-mismatch"]), report["loader"]
    (finding,) = report["checker"]
    assert finding[0] == "unreadable-net" and "limit" in finding[1]
    assert report["loader_s"] < SECONDS_BOUND and report["checker_s"] < SECONDS_BOUND, report
    assert report["peak_mb"] < MEMORY_BOUND_MB, report


def test_a_file_over_the_size_limit_is_reported_as_too_large_by_the_loader(
        tmp_path: Path) -> None:
    bundle = load_bundle(hostile_bundle(tmp_path, SHIPPED[VICTIM] + b" " * MAX_BYTES))
    message = loader_rejects(bundle)
    assert "limit" in message or "large" in message, message


@pytest.mark.parametrize("case", ["billion-laughs-utf16", "external-entity-utf16",
                                  "doctype-after-4kb"])
def test_every_dtd_is_refused_as_a_dtd_whatever_the_encoding_or_position(
        case: str, secret: Path) -> None:
    if case == "doctype-after-4kb":
        data = (b'<?xml version="1.0"?>\n<!--' + b"x" * 5000 + b'-->\n'
                b'<!DOCTYPE pnml SYSTEM "file://' + str(secret / "secret.txt").encode()
                + b'">\n' + _body())
    else:
        data = HOSTILE[case][0](secret)
    result = outcome(data)
    assert isinstance(result, PnmlError) and result.code == "pnml-dtd", result


class _Recorder(http.server.BaseHTTPRequestHandler):
    hits: ClassVar[list[str]] = []

    def do_GET(self) -> None:  # the stdlib's name
        _Recorder.hits.append(self.path)
        self.send_response(200)
        self.end_headers()
        self.wfile.write(b'<!ENTITY x "fetched">')

    def log_message(self, format: str, *args: Any) -> None:  # the stdlib's signature
        pass


@pytest.fixture
def http_trap() -> Iterator[str]:
    """A web server on 127.0.0.1 that records every request (nothing may reach it)."""
    server = http.server.HTTPServer(("127.0.0.1", 0), _Recorder)
    _Recorder.hits = []
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


def test_no_reader_ever_fetches_an_external_dtd_or_entity(http_trap: str,
                                                          tmp_path: Path) -> None:
    url = http_trap.encode()
    late = (b'<?xml version="1.0"?>\n<!--' + b"x" * 5000 + b'-->\n'
            b'<!DOCTYPE pnml SYSTEM "' + url + b'/dtd">\n' + _body())
    cases = {"late-doctype": late,
             "entity": _with_doctype(b'<!DOCTYPE pnml [<!ENTITY x SYSTEM "' + url + b'/e">]>',
                                     b"&x;"),
             "entity-utf16": utf16(_with_doctype(
                 b'<!DOCTYPE pnml [<!ENTITY x SYSTEM "' + url + b'/e16">]>', b"&x;")),
             "xinclude": _body().replace(b"<text>crosswalk</text>", b'<text><xi:include xmlns:'
                                         b'xi="http://www.w3.org/2001/XInclude" href="' + url
                                         + b'/xi" parse="text"/></text>', 1)}
    for name, data in cases.items():
        directory = hostile_bundle(tmp_path / name, data)
        bundle = load_bundle(directory)
        checker_load([directory / f"{VICTIM}.pnml"])
        for net in bundle.nets.values():
            assert "fetched" not in repr(net)
    assert _Recorder.hits == []
    # The sanity check of the trap itself: it does record a plain request.
    with socket.create_connection(("127.0.0.1", int(http_trap.rsplit(":", 1)[1]))) as s:
        s.sendall(b"GET /probe HTTP/1.0\r\n\r\n")
        s.recv(100)
    assert _Recorder.hits == ["/probe"]


LONG_PAGE = """
import sys, time
from rulecore.pnml import PNML_NS, PTNET_TYPE, PnmlError, read_pnml
body = b"".join(b'<place id="p%d"/>' % i for i in range(100_000))
data = (b'<pnml xmlns="%s"><net id="n" type="%s"><page id="pg">' % (PNML_NS.encode(),
        PTNET_TYPE.encode()) + body + b"</page></net></pnml>")
assert len(data) < 4 * 1024 * 1024
try:
    read_pnml(data)
except PnmlError as exc:
    print(exc)
"""


def test_a_file_of_100k_elements_under_the_size_limit_is_read_or_rejected_in_bounded_time(
) -> None:
    try:
        subprocess.run([sys.executable, "-c", LONG_PAGE], cwd=ROOT, timeout=SECONDS_BOUND / 2,
                       capture_output=True, check=True)
    except subprocess.TimeoutExpired:
        pytest.fail(f"reading a 2 MB file did not finish in {SECONDS_BOUND / 2} s")


def test_a_fifo_in_place_of_a_net_file_does_not_hang_the_loader(tmp_path: Path) -> None:
    directory = hostile_bundle(tmp_path, SHIPPED[VICTIM])
    victim = directory / f"{VICTIM}.pnml"
    victim.unlink()
    os.mkfifo(victim)
    code = "from dispatcher.deploy.loader import load_bundle; import sys; load_bundle(sys.argv[1])"
    try:
        subprocess.run([sys.executable, "-c", code, str(directory)], cwd=ROOT, timeout=5,
                       capture_output=True, check=True)
    except subprocess.TimeoutExpired:
        pytest.fail("load_bundle blocked on a FIFO")


def test_a_fifo_in_a_folder_does_not_hang_the_checker(tmp_path: Path) -> None:
    (tmp_path / "start.pnml").write_bytes(SHIPPED["start"])
    os.mkfifo(tmp_path / "x.pnml")
    try:
        proc = subprocess.run([sys.executable, "-m", "rulelang.cli.main", "check", str(tmp_path)],
                              cwd=ROOT, timeout=5, capture_output=True, text=True, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail("rulelang check blocked on a FIFO")
    assert proc.returncode in (1, 2) and "x.pnml" in proc.stdout + proc.stderr


def test_a_non_integer_activation_priority_is_a_pnml_error(tmp_path: Path) -> None:
    data = SHIPPED[VICTIM].replace(b'<rl:activation priority="', b'<rl:activation priority="x', 1)
    assert data != SHIPPED[VICTIM]
    result = outcome(data)
    assert isinstance(result, PnmlError) and result.code == "pnml-ext", result


def test_the_check_command_reports_a_hostile_file_without_a_traceback(
        secret: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for case in ("billion-laughs", "arc-to-nowhere", "external-entity", "wrong-namespace"):
        path = secret / f"{case}.pnml"
        path.write_bytes(HOSTILE[case][0](secret))
        code = cli_main(["check", str(path)])
        out = capsys.readouterr()
        assert code == 1, case
        text = out.out + out.err
        assert "cannot be checked" in text and str(path) in text, text
        assert "Traceback" not in text and SECRET not in text


# --------------------------------------------------------------------------- keeps running


def test_a_dispatcher_refuses_every_hostile_bundle_and_keeps_driving_with_the_nets_it_had(
        secret: Path) -> None:
    """The stop-intersection scenario runs while, half-way, the host tries to reload each
    hostile bundle the way the ROS node does (load_for_dispatch, swap only without errors):
    every one is refused and the run decides exactly what a run without reloads decides."""
    good = load_bundle(NETS)
    scenario = load_scenario(ROOT / "scenarios" / "stop_intersection.yaml")
    clean = Simulation(good, scenario).run()
    bundles = [hostile_bundle(secret / f"b-{case}", make(secret))
               for case, (make, _) in sorted(HOSTILE.items())]
    refused: list[str] = []
    sim: Simulation

    def on_record(rec: dict[str, Any]) -> None:
        if rec["kind"] == "message" and rec["t"] >= 20.0 and not refused:
            for directory in bundles:
                loaded = load_for_dispatch(directory)
                if loaded.errors:
                    refused.append(directory.name)
                else:
                    sim.engine.swap(loaded.bundle.programs.values(), loaded.params)

    sim = Simulation(good, scenario, on_record=on_record)
    result = sim.run()
    assert refused == [b.name for b in bundles]
    assert result.failures == clean.failures
    commands = [r for r in result.records if r["kind"] in ("command", "fire")]
    assert commands == [r for r in clean.records if r["kind"] in ("command", "fire")]
    assert set(sim.engine.nets) == set(good.programs)


def test_the_shipped_nets_still_load_cleanly_through_both_readers(tmp_path: Path) -> None:
    """The baseline the hostile cases are measured against: same helpers, good files."""
    directory = write_bundle(tmp_path, {n: SHIPPED[n] for n in (VICTIM, "start")})
    report = probe(directory, directory / f"{VICTIM}.pnml")
    assert report["loaded"] == sorted([VICTIM, "start"])
    assert [c for c, _ in report["loader"]] == ["net-not-loaded"]  # start runs the selector
    assert report["checker_nets"] == [VICTIM]
    shutil.rmtree(directory)
