"""ISO/IEC 15909-2 PNML for the net model: the format's vocabulary, and reading it back safely.

The P/T structure is plain PNML (any PNML tool opens it); the interpretation lives in
``<toolspecific tool="rulelang">`` in the namespace `NS`. Reading is hardened against hostile
files (no DTD, no entities, no network, a size limit) because the dispatcher on the car reads
these files; it also reads plain P/T nets from other tools (kind ``plain``), for the checker.
Writing is `rulecore.pnml_write`.
"""

from __future__ import annotations

import functools
import math
import os
import stat
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from lxml import etree

from rulecore.errors import InputError
from rulecore.netmodel import (
    MAX_QOS_DEPTH,
    MOTION_ROLES,
    QOS_PROFILES,
    QOS_SETTINGS,
    RANGE_OPS,
    Action,
    Activation,
    Binary,
    Call,
    CancelTimer,
    CommandBinding,
    Const,
    EndedTrigger,
    EventBinding,
    Expr,
    FieldRange,
    ImmediateTrigger,
    KillNet,
    LeadsTo,
    Marked,
    MessageTrigger,
    Net,
    Never,
    NeverSendAfter,
    Param,
    Place,
    Property,
    Publish,
    Qos,
    Ref,
    RunNet,
    Scalar,
    SetGlobal,
    SourceRef,
    StartTimer,
    StateAnd,
    StateFormula,
    StateNot,
    StateOr,
    TimeoutTrigger,
    Transition,
    Trigger,
    Unary,
    Variable,
)

PNML_NS = "http://www.pnml.org/version-2009/grammar/pnml"
PTNET_TYPE = "http://www.pnml.org/version-2009/grammar/ptnet"
NS = "urn:rulelang:pnml:1"
TOOL = "rulelang"
# Reader limits (docs/pnml-extension.md, "Reader limits"). The defaults cover every net of a
# rulebook of ~100 behaviours; a bigger bundle declares the sizes it needs in its manifest
# (`limits`, written by the compiler from the files it wrote: `ReadLimits.covering`), up to
# the ceilings, which no file can raise: a bound against hostile files.
MAX_BYTES = 8 * 1024 * 1024
MAX_ELEMENTS = 200_000
CEILING_BYTES = 256 * 1024 * 1024
CEILING_ELEMENTS = 4_000_000
# A page with more objects than this is validated in chunks of this many (see `validate`).
VALIDATE_CHUNK = 500

_P = f"{{{PNML_NS}}}"
_R = f"{{{NS}}}"


@dataclass(frozen=True, slots=True)
class Box:
    """A node's PNML `<graphics>`: its centre (`<position>`) and size (`<dimension>`), in
    points, x to the right and y downwards as ISO/IEC 15909-2 has it."""

    x: float
    y: float
    width: float
    height: float



@dataclass(frozen=True, slots=True)
class ReadLimits:
    """How large a net file the readers accept: bytes, and XML elements (parsed, validated
    and read in time linear in them)."""

    max_bytes: int = MAX_BYTES
    max_elements: int = MAX_ELEMENTS

    def covering(self, nbytes: int, elements: int) -> ReadLimits:
        """These limits raised to admit a file of `nbytes` bytes and `elements` elements
        (with a quarter of headroom, so a small edit of a rule does not need new limits),
        never above the ceilings."""
        def up(have: int, need: int, ceiling: int) -> int:
            return have if need <= have else min(ceiling, need + need // 4)
        return ReadLimits(up(self.max_bytes, nbytes, CEILING_BYTES),
                          up(self.max_elements, elements, CEILING_ELEMENTS))

    @classmethod
    def from_json(cls, raw: Any) -> ReadLimits:
        """The `limits` block of a manifest (`{"max_bytes": N, "max_elements": N}`, each
        optional); raises ValueError for anything else or above the ceilings."""
        if raw is None:
            return cls()
        if not isinstance(raw, dict) or set(raw) - {"max_bytes", "max_elements"}:
            raise ValueError("'limits' must be an object with max_bytes and/or max_elements")
        values = {}
        for key, ceiling in (("max_bytes", CEILING_BYTES), ("max_elements", CEILING_ELEMENTS)):
            value = raw.get(key, getattr(DEFAULT_LIMITS, key))
            if not (isinstance(value, int) and not isinstance(value, bool)
                    and 1 <= value <= ceiling):
                raise ValueError(f"limits.{key} must be a whole number in 1..{ceiling}")
            values[key] = value
        return cls(**values)

    def to_json(self) -> dict[str, int]:
        return {"max_bytes": self.max_bytes, "max_elements": self.max_elements}


DEFAULT_LIMITS = ReadLimits()


@dataclass
class PnmlError(InputError):
    """A PNML file that cannot be read: `code` is stable, `where` names the element."""

    code: str
    message: str
    where: str = ""
    line: int | None = None

    def __str__(self) -> str:
        loc = f" (at {self.where}{'' if self.line is None else f', line {self.line}'})"
        return f"{self.code}: {self.message}{loc if self.where or self.line else ''}"


@functools.cache
def _schema() -> etree.RelaxNG:
    grammar = resources.files("rulecore") / "pnml_grammar" / "ptnet.pntd"
    with resources.as_file(grammar) as path:
        return etree.RelaxNG(etree.parse(str(path), _safe_parser()))


def _safe_parser() -> etree.XMLParser:
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                           dtd_validation=False, huge_tree=False, remove_comments=True)


def validate(doc: etree._ElementTree) -> list[str]:
    """Errors of `doc` against the official PNML P/T grammar (empty when valid).

    libxml2 validates a page's content (an interleave of any number of places, transitions,
    arcs and pages) in time quadratic in its length: 5 s at 200,000 elements. The grammar
    allows any number of each object in any order, so a big page is valid exactly when the
    document with the page emptied is, and so is each chunk of its objects on a page of its
    own, given the ids are unique across the page and every arc joins ids that exist: those
    two are checked here (libxml2 checks them within one document), and a chunk's document
    holds a bare stand-in (`<place id=".."/>`, valid PNML) for each node its arcs join that
    another chunk holds. Linear time; a big page inside another is validated whole (the
    element limit bounds it)."""
    schema = _schema()
    objects = _chunked_pages(doc)
    if objects is None:
        return [] if schema.validate(doc) else _errors(schema)
    errors = _id_problems(doc)
    kinds = {el.get("id", ""): str(el.tag) for el in doc.iter(*_NODES)}
    try:
        for page, objs in objects.items():  # every big page emptied of its objects
            for obj in objs:
                page.remove(obj)
        if not schema.validate(doc):
            errors += _errors(schema)
        for page, objs in objects.items():
            for at in range(0, len(objs), VALIDATE_CHUNK):
                errors += _validate_chunk(schema, page, objs[at:at + VALIDATE_CHUNK], kinds)
    finally:
        for page, objs in objects.items():
            page.extend(objs)  # the objects keep their order, all that reading depends on
    return errors


_OBJECTS = {_P + t for t in ("place", "transition", "arc", "page", "referencePlace",
                             "referenceTransition")}
_NODES = tuple(t for t in _OBJECTS if t not in (_P + "arc", _P + "page"))


def _chunked_pages(doc: etree._ElementTree) -> dict[etree._Element, list[etree._Element]] | None:
    """Big pages -> their objects, or None to validate the document whole."""
    big = [p for p in doc.iter(_P + "page") if len(p) > VALIDATE_CHUNK]
    if not big or any(a in big for p in big for a in p.iterancestors(_P + "page")):
        return None
    return {page: [c for c in page if c.tag in _OBJECTS] for page in big}


def _validate_chunk(schema: etree.RelaxNG, page: etree._Element,
                    chunk: list[etree._Element], kinds: dict[str, str]) -> list[str]:
    """Validate `chunk` (objects of `page`, moved here for the call) as the one page of a
    document of its own, with stand-ins for the nodes its arcs join outside it."""
    root = etree.Element(_P + "pnml", nsmap={None: PNML_NS})  # type: ignore[dict-item]
    net = page.getparent()
    while net is not None and net.tag != _P + "net":
        net = net.getparent()
    net_el = etree.SubElement(root, _P + "net", id="chunk",
                              type=net.get("type", "") if net is not None else PTNET_TYPE)
    page_el = etree.SubElement(net_el, _P + "page", id=page.get("id", "page"))
    # Only a page object has objects inside it (lxml's tag-filtered iter is slow per call).
    inner = [el for c in chunk if c.tag == _P + "page" for el in c.iter(*_OBJECTS)]
    held = {c.get("id") for c in chunk} | {el.get("id") for el in inner}
    arcs = [c for c in chunk if c.tag == _P + "arc"] + [el for el in inner
                                                         if el.tag == _P + "arc"]
    for arc in arcs:
        for end in (arc.get("source"), arc.get("target")):
            if end is not None and end not in held and end in kinds:
                etree.SubElement(page_el, kinds[end], id=end)
                held.add(end)
    page_el.extend(chunk)
    try:
        return [] if schema.validate(root.getroottree()) else _errors(schema)
    finally:
        for obj in chunk:
            page_el.remove(obj)


def _id_problems(doc: etree._ElementTree) -> list[str]:
    """Ids used twice, and arcs joining an id that is not a node (what libxml2 would say)."""
    seen: set[str] = set()
    out = []
    for el in doc.iter(*_OBJECTS, _P + "net"):
        i = el.get("id")
        if i is not None and i in seen:
            out.append(f"line {el.sourceline}: id {i!r} is used twice")
        seen.add(i or "")
    for arc in doc.iter(_P + "arc"):
        for end in (arc.get("source"), arc.get("target")):
            if end is not None and end not in seen:
                out.append(f"line {arc.sourceline}: arc joins {end!r}, which no node has")
    return out


def _errors(schema: etree.RelaxNG) -> list[str]:
    return [f"line {e.line}: {e.message}" for e in schema.error_log]


@functools.cache
def _extension_schema() -> etree.RelaxNG:
    grammar = resources.files("rulecore") / "pnml_grammar" / "rulelang.rng"
    with resources.as_file(grammar) as path:
        return etree.RelaxNG(etree.parse(str(path), _safe_parser()))


def validate_extension(doc: etree._ElementTree) -> list[str]:
    """Errors of the rulelang toolspecific payloads of `doc` against the RELAX NG grammar of
    the rl: vocabulary (pnml_grammar/rulelang.rng, docs/pnml-extension.md); empty when valid."""
    schema = _extension_schema()
    errors: list[str] = []
    for ts in doc.iter(_P + "toolspecific"):
        if ts.get("tool") != TOOL:
            continue
        for payload in ts:
            if isinstance(payload.tag, str) and not schema.validate(etree.ElementTree(payload)):
                errors += [f"line {e.line}: {e.message}" for e in schema.error_log]
    return errors


def read_limited(path: Path, limit: int = MAX_BYTES) -> bytes:
    """A file's bytes, for every bounded reader of the project's files (nets, manifests,
    bundle records, keys, policies): refuses what is not a regular file and what is over
    `limit`, without reading more than `limit` + 1 bytes. The file is opened non-blocking and
    checked with fstat on the open descriptor, so a FIFO (or one swapped in after a check)
    never blocks the reader. Raises `PnmlError` (or `OSError` for I/O)."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise PnmlError("pnml-file", f"{path.name!r} is not a regular file")
        if st.st_size > limit:
            raise PnmlError("pnml-too-large", f"file is {st.st_size} bytes, the limit is {limit}")
        chunks: list[bytes] = []
        size = 0
        while size <= limit:
            chunk = os.read(fd, limit + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > limit:  # it grew between the stat and the read
        raise PnmlError("pnml-too-large", f"file is over the limit of {limit} bytes")
    return data


def _declares_dtd(data: bytes) -> bool:
    """Whether the text declares a DTD or entities, in UTF-8 or UTF-16/32 (libxml2 would
    otherwise meet an entity bomb while parsing and fail with an unclear error)."""
    text = data
    if data[:2] in (b"\xff\xfe", b"\xfe\xff") or b"\x00" in data[:4]:
        for encoding in ("utf-32", "utf-16", "utf-16-le", "utf-16-be"):
            try:
                text = data.decode(encoding).encode("utf-8")
                break
            except UnicodeDecodeError:
                continue
    lowered = text.lower()
    return b"<!doctype" in lowered or b"<!entity" in lowered


def parse_document(data: bytes, max_bytes: int = MAX_BYTES,
                   max_elements: int = MAX_ELEMENTS) -> etree._ElementTree:
    """Parse PNML bytes safely; raise `PnmlError` for anything hostile or malformed."""
    if len(data) > max_bytes:
        raise PnmlError("pnml-too-large", f"file is {len(data)} bytes, the limit is {max_bytes}")
    if _declares_dtd(data):
        raise PnmlError("pnml-dtd", "DTDs and entity declarations are not allowed in a net file")
    try:
        root = etree.fromstring(data, _safe_parser())
    except etree.XMLSyntaxError as exc:
        raise PnmlError("pnml-xml", f"not well-formed XML: {exc.msg}", line=exc.lineno) from None
    # The byte check above is a fast path; this one sees a DOCTYPE in any encoding or place
    # (entities were neither loaded nor expanded while parsing).
    doc = root.getroottree()
    info: Any = doc.docinfo  # the stubs lack `doctype`
    if info.doctype or info.internalDTD is not None:
        raise PnmlError("pnml-dtd", "DTDs and entity declarations are not allowed in a net file")
    elements = sum(1 for _ in root.iter())
    if elements > max_elements:
        # Parsing, validation and reading are linear in them; the limit bounds memory.
        raise PnmlError("pnml-too-large", f"file has {elements} XML elements, the limit is "
                        f"{max_elements}")
    return doc


def _line(el: etree._Element) -> int | None:
    line = getattr(el, "sourceline", None)  # the stubs type it oddly; it is an int or None
    return line if isinstance(line, int) else None


def _req(el: etree._Element, attr: str) -> str:
    value = el.get(attr)
    if value is None:
        raise PnmlError("pnml-ext", f"<{etree.QName(el).localname}> lacks attribute {attr!r}",
                        where=el.get("id", ""), line=_line(el))
    return value


def _parse_scalar(text: str, type_: str, el: etree._Element) -> Scalar:
    try:
        if type_ == "bool":
            if text not in ("true", "false"):
                raise ValueError(text)
            return text == "true"
        if type_ == "int":
            return int(text)
        if type_ == "float":
            value = float(text)
            if not math.isfinite(value):  # no rule can write one: a hostile or broken file
                raise ValueError(text)
            return value
        if type_ == "string":
            return text
    except ValueError:
        pass
    raise PnmlError("pnml-ext", f"bad {type_} value {text!r}", line=_line(el))


def _children(el: etree._Element, tag: str | None = None) -> list[etree._Element]:
    return [c for c in el if isinstance(c.tag, str) and c.tag.startswith(_R)
            and (tag is None or c.tag == _R + tag)]


def _one(el: etree._Element, tag: str) -> etree._Element | None:
    found = _children(el, tag)
    return found[0] if found else None


_UNARY = {"not", "-"}
_BINARY = {"and", "or", "==", "!=", "<", "<=", ">", ">=", "+", "-", "*", "/", "%"}
_MAX_DEPTH = 64  # expression nesting; the compiler never comes near it


def _read_expr(el: etree._Element, depth: int = 0) -> Expr:
    if depth > _MAX_DEPTH:
        raise PnmlError("pnml-ext", "expression nested too deeply", line=_line(el))
    tag = etree.QName(el).localname
    kids = _children(el)
    if tag == "const":
        return Const(_parse_scalar(el.text or "", _req(el, "type"), el))
    if tag == "ref":
        kind = _req(el, "kind")
        if kind not in ("event", "param", "global", "input", "state"):
            raise PnmlError("pnml-ext", f"unknown ref kind {kind!r}", line=_line(el))
        path = tuple(p for p in el.get("path", "").split(".") if p)
        return Ref(kind, _req(el, "name"), path)  # type: ignore[arg-type]
    if tag == "unary" and len(kids) == 1 and el.get("op") in _UNARY:
        return Unary(el.get("op"), _read_expr(kids[0], depth + 1))  # type: ignore[arg-type]
    if tag == "binary" and len(kids) == 2 and el.get("op") in _BINARY:
        return Binary(el.get("op"), _read_expr(kids[0], depth + 1),  # type: ignore[arg-type]
                      _read_expr(kids[1], depth + 1))
    if tag == "call":
        return Call(_req(el, "fn"), tuple(_read_expr(k, depth + 1) for k in kids))
    raise PnmlError("pnml-ext", f"malformed expression <{tag}>", line=_line(el))


def _read_single_expr(el: etree._Element | None) -> Expr | None:
    if el is None:
        return None
    kids = _children(el)
    if len(kids) != 1:
        raise PnmlError("pnml-ext", f"<{etree.QName(el).localname}> needs one expression",
                        line=_line(el))
    return _read_expr(kids[0])


def _read_source(el: etree._Element) -> SourceRef | None:
    src = _one(el, "source")
    if src is None:
        return None
    try:
        return SourceRef(_req(src, "file"), int(_req(src, "line")), int(_req(src, "col")))
    except ValueError:
        raise PnmlError("pnml-ext", "bad source position", line=_line(src)) from None


def _read_actions(box: etree._Element | None) -> tuple[Action, ...]:
    if box is None:
        return ()
    out: list[Action] = []
    for a in _children(box):
        tag = etree.QName(a).localname
        if tag == "publish":
            fields = tuple((tuple(_req(f, "path").split(".")), _need(_read_single_expr(f), f))
                           for f in _children(a, "field"))
            out.append(Publish(_req(a, "command"), _req(a, "topic"), _req(a, "type"), fields))
        elif tag == "set":
            out.append(SetGlobal(_req(a, "name"), _need(_read_single_expr(a), a)))
        elif tag == "start-timer":
            out.append(StartTimer(_req(a, "timer"), _need(_read_single_expr(a), a)))
        elif tag == "cancel-timer":
            out.append(CancelTimer(_req(a, "timer")))
        elif tag == "run":
            mode = a.get("mode", "parallel")
            if mode not in ("serial", "parallel"):
                raise PnmlError("pnml-ext", f"unknown run mode {mode!r}", line=_line(a))
            args = tuple((_req(g, "name"), _need(_read_single_expr(g), g))
                         for g in _children(a, "arg"))
            out.append(RunNet(_req(a, "net"), args, mode,  # type: ignore[arg-type]
                              _read_single_expr(_one(a, "key")),
                              _read_single_expr(_one(a, "deadline"))))
        elif tag == "kill":
            out.append(KillNet(_req(a, "net"), _read_single_expr(_one(a, "unless"))))
        else:
            raise PnmlError("pnml-ext", f"unknown action <{tag}>", line=_line(a))
    return tuple(out)


def _read_command(c: etree._Element) -> CommandBinding:
    motion = c.get("motion", "")
    if motion and motion not in MOTION_ROLES:
        raise PnmlError("pnml-ext", f"unknown motion role {motion!r}", line=_line(c))
    path = c.get("motion-field", "")
    selects = c.get("selects", "")
    bounds: tuple[float, float] | None = None
    if c.get("motion-low") is not None or c.get("motion-high") is not None:
        try:
            bounds = (float(_req(c, "motion-low")), float(_req(c, "motion-high")))
        except ValueError:
            raise PnmlError("pnml-ext", "bad motion range", line=_line(c)) from None
        if not all(math.isfinite(b) for b in bounds) or bounds[0] > bounds[1]:
            raise PnmlError("pnml-ext", "bad motion range", line=_line(c))
    return CommandBinding(_req(c, "name"), _req(c, "topic"), _req(c, "type"),
                          c.get("module", ""), _read_source(c), _read_qos(c),
                          motion, tuple(path.split(".")) if path else (),
                          tuple(selects.split(".")) if selects else (),
                          tuple(c.get("choices", "").split()), bounds)


def _need(expr: Expr | None, el: etree._Element) -> Expr:
    if expr is None:
        raise PnmlError("pnml-ext", "missing expression", line=_line(el))
    return expr


def _read_trigger(el: etree._Element | None) -> Trigger:
    if el is None:
        return ImmediateTrigger()
    guard = _read_single_expr(_one(el, "guard"))
    kind = _req(el, "kind")
    if kind == "message":
        return MessageTrigger(_req(el, "event"), guard, el.get("current") == "true")
    if kind == "timeout":
        return TimeoutTrigger(_req(el, "timer"), guard)
    if kind == "ended":
        return EndedTrigger(_req(el, "net"), guard, el.get("deadline") == "true")
    if kind == "immediate":
        return ImmediateTrigger(guard)
    raise PnmlError("pnml-ext", f"unknown trigger kind {kind!r}", line=_line(el))


def _read_formula(el: etree._Element) -> StateFormula:
    tag = etree.QName(el).localname
    kids = _children(el)
    if tag == "marked":
        return Marked(_req(el, "place"))
    if tag == "not" and len(kids) == 1:
        return StateNot(_read_formula(kids[0]))
    if tag in ("and", "or") and len(kids) == 2:
        cls = StateAnd if tag == "and" else StateOr
        return cls(_read_formula(kids[0]), _read_formula(kids[1]))
    raise PnmlError("pnml-ext", f"malformed state formula <{tag}>", line=_line(el))


def _read_properties(info: etree._Element) -> tuple[Property, ...]:
    out: list[Property] = []
    for el in _children(info):
        tag = etree.QName(el).localname
        if tag == "never":
            kids = [k for k in _children(el) if k.tag != _R + "source"]
            if len(kids) != 1:
                raise PnmlError("pnml-ext", "<never> needs one formula", line=_line(el))
            out.append(Never(_req(el, "name"), _read_formula(kids[0]), _read_source(el)))
        elif tag == "never-send":
            out.append(NeverSendAfter(_req(el, "name"), _req(el, "command"),
                                      tuple(el.get("after", "").split()),
                                      tuple(el.get("until", "").split()), _read_source(el)))
        elif tag == "leads-to":
            kind = _req(el, "after-kind")
            if kind not in ("event", "place"):
                raise PnmlError("pnml-ext", f"bad after-kind {kind!r}", line=_line(el))
            out.append(LeadsTo(_req(el, "name"), _req(el, "after"), kind,  # type: ignore[arg-type]
                               _req(el, "reach"), _req(el, "before"), _read_source(el)))
    return tuple(out)


def _tool_info(el: etree._Element, tag: str) -> etree._Element | None:
    for ts in el.findall(_P + "toolspecific"):
        if ts.get("tool") == TOOL:
            return _one(ts, tag)
    return None


def _text_name(el: etree._Element) -> str:
    text = el.find(f"{_P}name/{_P}text")
    return (text.text or "").strip() if text is not None and text.text else el.get("id", "")


def _flatten_pages(el: etree._Element) -> Iterable[etree._Element]:
    for page in el.findall(_P + "page"):
        yield from page
        yield from _flatten_pages(page)


def _read_net(net_el: etree._Element) -> Net:
    net_name = _req(net_el, "id")
    if net_el.get("type") != PTNET_TYPE:
        raise PnmlError("pnml-net-type", f"unsupported net type {net_el.get('type')!r}; "
                        "only P/T nets are supported", where=net_name, line=_line(net_el))
    info = _tool_info(net_el, "net")
    elements = list(_flatten_pages(net_el))
    places: list[Place] = []
    trans_els: list[etree._Element] = []
    arcs: list[etree._Element] = []
    for el in elements:
        tag = etree.QName(el).localname if isinstance(el.tag, str) else ""
        if tag == "place":
            places.append(_read_place(el, info is None))
        elif tag == "transition":
            trans_els.append(el)
        elif tag == "arc":
            arcs.append(el)
        elif tag in ("referencePlace", "referenceTransition"):
            raise PnmlError("pnml-unsupported", "reference nodes are not supported",
                            where=el.get("id", ""), line=_line(el))
    transitions = _read_transitions(trans_els, arcs, {p.id for p in places}, net_name)
    if info is None:
        return Net(name=net_name, kind="plain", places=tuple(places),
                   transitions=tuple(transitions))
    kind = info.get("kind", "behaviour")
    if kind not in ("behaviour", "task", "selector", "plain"):
        raise PnmlError("pnml-ext", f"unknown net kind {kind!r}", where=net_name)
    return Net(
        name=net_name,
        kind=kind,  # type: ignore[arg-type]
        places=tuple(places),
        transitions=tuple(transitions),
        forever=info.get("forever") == "true",
        autostart=info.get("autostart") == "true",
        doc=(_one(info, "doc").text or "") if _one(info, "doc") is not None else "",  # type: ignore[union-attr]
        events=tuple(_read_event(e) for e in _children(info, "event")),
        commands=tuple(_read_command(c) for c in _children(info, "command")),
        params=tuple(_read_param(p) for p in _children(info, "param")),
        variables=tuple(_read_variable(v) for v in _children(info, "variable")),
        activation=_read_activation(_one(info, "activation")),
        properties=_read_properties(info),
        source_file=info.get("source-file", ""),
        source=_read_source(info),
    )


def _read_place(el: etree._Element, plain: bool) -> Place:
    pid = _req(el, "id")
    marking = el.find(f"{_P}initialMarking/{_P}text")
    tokens = 0
    if marking is not None:
        try:
            tokens = int((marking.text or "0").strip())
        except ValueError:
            raise PnmlError("pnml-marking", "initial marking is not a number",
                            where=pid, line=_line(el)) from None
    if tokens not in (0, 1):
        raise PnmlError("not-1-safe", f"initial marking puts {tokens} tokens in place {pid!r}; "
                        "nets must be binary (at most one token per place)",
                        where=pid, line=_line(el))
    name = _text_name(el)
    info = _tool_info(el, "place")
    if info is None:
        return Place(pid, name, initial=tokens == 1, end=plain and name == "END")
    return Place(pid, name, initial=tokens == 1, end=info.get("end") == "true",
                 entry=_read_actions(_one(info, "entry")), source=_read_source(info))


def _read_transitions(els: list[etree._Element], arcs: list[etree._Element],
                      place_ids: set[str], net_name: str) -> list[Transition]:
    ins: dict[str, list[str]] = {}
    outs: dict[str, list[str]] = {}
    trans_ids = {_req(t, "id") for t in els}
    for arc in arcs:
        src, dst, aid = _req(arc, "source"), _req(arc, "target"), arc.get("id", "")
        weight = arc.find(f"{_P}inscription/{_P}text")
        if weight is not None and (weight.text or "").strip() not in ("1", ""):
            raise PnmlError("pnml-unsupported", f"arc weight {weight.text!r}: only weight 1 "
                            "arcs are supported in binary nets", where=aid, line=_line(arc))
        if src in place_ids and dst in trans_ids:
            ins.setdefault(dst, []).append(src)
        elif src in trans_ids and dst in place_ids:
            outs.setdefault(src, []).append(dst)
        else:
            raise PnmlError("pnml-arc", f"arc {aid!r} must join a place and a transition "
                            f"of net {net_name!r} ({src!r} -> {dst!r})",
                            where=aid, line=_line(arc))
    result = []
    for el in els:
        tid = _req(el, "id")
        info = _tool_info(el, "transition")
        if info is None:
            result.append(Transition(tid, _text_name(el), tuple(ins.get(tid, ())),
                                     tuple(outs.get(tid, ())), ImmediateTrigger()))
            continue
        try:
            priority = int(info.get("priority", "0"))
        except ValueError:
            raise PnmlError("pnml-ext", "priority is not an integer", where=tid) from None
        result.append(Transition(
            tid, _text_name(el), tuple(ins.get(tid, ())), tuple(outs.get(tid, ())),
            _read_trigger(_one(info, "trigger")), _read_actions(_one(info, "actions")),
            priority, _read_source(info), info.get("abort") == "true",
            info.get("internal") == "true"))
    return result


def _read_event(e: etree._Element) -> EventBinding:
    return EventBinding(_req(e, "name"), _req(e, "topic"), _req(e, "type"),
                        _read_single_expr(_one(e, "where")), e.get("module", ""),
                        _read_source(e), _read_qos(e),
                        tuple(_read_range(r) for r in _children(e, "valid")),
                        tuple(p for p in e.get("about", "").split(".") if p))


def _read_qos(binding: etree._Element) -> Qos | None:
    el = _one(binding, "qos")
    if el is None:
        return None
    profile = el.get("profile", "default")
    if profile not in QOS_PROFILES:
        raise PnmlError("pnml-ext", f"unknown QoS profile {profile!r}", line=_line(el))
    values: dict[str, Any] = {}
    for key, allowed in QOS_SETTINGS.items():
        value = el.get(key)
        if value is None:
            continue
        if key == "depth":
            if not value.isdigit() or not 1 <= int(value) <= MAX_QOS_DEPTH:
                raise PnmlError("pnml-ext", f"QoS depth {value!r} is not an integer in "
                                f"1..{MAX_QOS_DEPTH}", line=_line(el))
            values[key] = int(value)
        elif value not in allowed:
            raise PnmlError("pnml-ext", f"QoS {key} {value!r} is not one of "
                            f"{', '.join(allowed)}", line=_line(el))
        else:
            values[key] = value
    return Qos(profile, values.get("reliability"), values.get("durability"),
               values.get("depth"))


def _read_range(el: etree._Element) -> FieldRange:
    path = tuple(_req(el, "path").split("."))
    op = _req(el, "op")
    if op not in RANGE_OPS or not all(path):
        raise PnmlError("pnml-ext", f"bad valid range {'.'.join(path)} {op}", line=_line(el))
    bound = _parse_scalar(_req(el, "bound"), "float", el)
    return FieldRange(path, op, float(bound))


def _read_param(p: etree._Element) -> Param:
    type_ = _req(p, "type")
    bounds = p.get("low"), p.get("high")
    range_: tuple[float, float] | None = None
    if bounds != (None, None):
        if None in bounds or type_ not in ("int", "float"):
            raise PnmlError("pnml-ext", f"parameter {p.get('name')!r}: a range needs low and "
                            "high, on an int or float parameter", line=_line(p))
        low, high = (float(_parse_scalar(b or "", "float", p)) for b in bounds)
        if not low <= high:
            raise PnmlError("pnml-ext", f"parameter {p.get('name')!r}: range {low}..{high} is "
                            "empty", line=_line(p))
        range_ = (low, high)
    return Param(_req(p, "name"), type_,  # type: ignore[arg-type]
                 _parse_scalar(_req(p, "default"), type_, p), _read_source(p), range_)


def _read_variable(v: etree._Element) -> Variable:
    type_ = _req(v, "type")
    initial = v.get("initial")
    kind = v.get("kind", "global")
    return Variable(_req(v, "name"), type_,  # type: ignore[arg-type]
                    None if initial is None or type_ in ("message", "any")
                    else _parse_scalar(initial, type_, v),
                    v.get("message-type", ""), kind, _read_source(v),  # type: ignore[arg-type]
                    v.get("follows", ""))


def _read_activation(el: etree._Element | None) -> Activation | None:
    if el is None:
        return None
    trigger = _read_trigger(_one(el, "trigger"))
    if not isinstance(trigger, MessageTrigger):
        raise PnmlError("pnml-ext", "an activation needs a message trigger", line=_line(el))
    try:
        priority = int(_req(el, "priority"))
    except ValueError:
        raise PnmlError("pnml-ext", "activation priority is not an integer",
                        line=_line(el)) from None
    interruptible = el.get("interruptible", "never")
    if interruptible not in ("never", "priority", "listed"):
        raise PnmlError("pnml-ext", f"unknown interruptible {interruptible!r}", line=_line(el))
    return Activation(trigger, priority,
                      _need(_read_single_expr(_one(el, "timeout")), el),
                      tuple((_req(a, "name"), _need(_read_single_expr(a), a))
                            for a in _children(el, "arg")),
                      _read_source(el), interruptible,  # type: ignore[arg-type]
                      tuple(el.get("by", "").split()), tuple(el.get("atomic", "").split()))


def read_graphics(data: bytes, max_bytes: int = MAX_BYTES) -> dict[str, Box]:
    """Node id -> the `<graphics>` box of every place and transition that has a position (a
    missing dimension reads as 0 x 0). The net model carries no layout: it does not change
    what a net does, so only the tools that draw or export read it."""
    out: dict[str, Box] = {}
    for el in parse_document(data, max_bytes).iter(_P + "place", _P + "transition"):
        pos = el.find(f"{_P}graphics/{_P}position")
        if pos is None:
            continue
        dim = el.find(f"{_P}graphics/{_P}dimension")
        try:
            values = [float(e.get(k, "")) for e in (pos, dim) if e is not None for k in "xy"]
        except ValueError:
            raise PnmlError("pnml-graphics", "a position or dimension is not a number",
                            where=el.get("id", ""), line=_line(el)) from None
        if not all(math.isfinite(v) for v in values):
            raise PnmlError("pnml-graphics", "a position or dimension is not finite",
                            where=el.get("id", ""), line=_line(el))
        out[el.get("id", "")] = Box(*values, *([0.0, 0.0] if dim is None else []))
    return out


def read_pnml(data: bytes, *, check_grammar: bool = True, max_bytes: int | None = None,
              limits: ReadLimits = DEFAULT_LIMITS) -> list[Net]:
    """Every net of a PNML document. Raises `PnmlError` on anything it cannot accept."""
    doc = parse_document(data, limits.max_bytes if max_bytes is None else max_bytes,
                         limits.max_elements)
    root = doc.getroot()
    if root.tag != _P + "pnml":
        raise PnmlError("pnml-root", f"root element is <{etree.QName(root).localname}> in "
                        f"namespace {etree.QName(root).namespace!r}, not PNML 2009 <pnml>",
                        line=_line(root))
    if check_grammar:
        errors = validate(doc)
        if errors:
            raise PnmlError("pnml-grammar", "does not validate against the PNML P/T grammar: "
                            + "; ".join(errors[:3]))
    nets = [_read_net(n) for n in root.findall(_P + "net")]
    if not nets:
        raise PnmlError("pnml-empty", "the document holds no <net>")
    return nets
