"""Writing the net model as ISO/IEC 15909-2 PNML (`build_pnml`, `render_pnml`).

The P/T structure is plain PNML; the interpretation goes into ``<toolspecific
tool="rulelang">`` in the namespace `rulecore.pnml.NS` (docs/pnml-extension.md), and a layout
into each node's `<graphics>`. Reading it back is `rulecore.pnml`.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from lxml import etree

from rulecore import __version__
from rulecore.netmodel import (
    Action,
    Binary,
    CancelTimer,
    Const,
    EndedTrigger,
    Expr,
    Marked,
    MessageTrigger,
    Net,
    Never,
    NeverSendAfter,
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
    TimeoutTrigger,
    Trigger,
    Unary,
    arc_id,
)
from rulecore.pnml import NS, PNML_NS, PTNET_TYPE, TOOL, Box

_P = f"{{{PNML_NS}}}"
_R = f"{{{NS}}}"

# The ISO grammar's dimension is a positive decimal of at most 4 digits, one after the point.
_MIN_DIMENSION, _MAX_DIMENSION = 0.1, 999.9


def _scalar_type(value: Scalar) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "int"
    if isinstance(value, float):
        return "float"
    return "string"


def _scalar_text(value: Scalar) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value) if isinstance(value, float) else str(value)


def _el(parent: etree._Element, tag: str, **attrs: str) -> etree._Element:
    return etree.SubElement(parent, _R + tag, {k.replace("_", "-"): v for k, v in attrs.items()})


def _write_expr(parent: etree._Element, expr: Expr) -> None:
    if isinstance(expr, Const):
        _el(parent, "const", type=_scalar_type(expr.value)).text = _scalar_text(expr.value)
    elif isinstance(expr, Ref):
        attrs = {"kind": expr.kind, "name": expr.name}
        if expr.path:
            attrs["path"] = ".".join(expr.path)
        _el(parent, "ref", **attrs)
    elif isinstance(expr, Unary):
        _write_expr(_el(parent, "unary", op=expr.op), expr.operand)
    elif isinstance(expr, Binary):
        node = _el(parent, "binary", op=expr.op)
        _write_expr(node, expr.left)
        _write_expr(node, expr.right)
    else:
        node = _el(parent, "call", fn=expr.fn)
        for arg in expr.args:
            _write_expr(node, arg)


def _write_source(parent: etree._Element, src: SourceRef | None) -> None:
    if src is not None:
        _el(parent, "source", file=src.file, line=str(src.line), col=str(src.col))


def _write_actions(parent: etree._Element, tag: str, actions: Iterable[Action]) -> None:
    actions = list(actions)
    if not actions:
        return
    box = _el(parent, tag)
    for a in actions:
        if isinstance(a, Publish):
            node = _el(box, "publish", command=a.command, topic=a.topic, type=a.type)
            for path, value in a.fields:
                _write_expr(_el(node, "field", path=".".join(path)), value)
        elif isinstance(a, SetGlobal):
            _write_expr(_el(box, "set", name=a.name), a.value)
        elif isinstance(a, StartTimer):
            _write_expr(_el(box, "start-timer", timer=a.timer), a.seconds)
        elif isinstance(a, CancelTimer):
            _el(box, "cancel-timer", timer=a.timer)
        elif isinstance(a, RunNet):
            node = _el(box, "run", net=a.net, mode=a.mode)
            for name, value in a.args:
                _write_expr(_el(node, "arg", name=name), value)
            if a.key is not None:
                _write_expr(_el(node, "key"), a.key)
            if a.deadline is not None:
                _write_expr(_el(node, "deadline"), a.deadline)
        else:
            node = _el(box, "kill", net=a.net)
            if a.unless is not None:
                _write_expr(_el(node, "unless"), a.unless)


def _write_trigger(parent: etree._Element, trigger: Trigger) -> None:
    if isinstance(trigger, MessageTrigger):
        node = _el(parent, "trigger", kind="message", event=trigger.event)
        if trigger.current:
            node.set("current", "true")
    elif isinstance(trigger, TimeoutTrigger):
        node = _el(parent, "trigger", kind="timeout", timer=trigger.timer)
    elif isinstance(trigger, EndedTrigger):
        node = _el(parent, "trigger", kind="ended", net=trigger.net)
        if trigger.deadline:
            node.set("deadline", "true")
    else:
        node = _el(parent, "trigger", kind="immediate")
    if trigger.guard is not None:
        _write_expr(_el(node, "guard"), trigger.guard)


def _write_formula(parent: etree._Element, f: StateFormula) -> None:
    if isinstance(f, Marked):
        _el(parent, "marked", place=f.place)
    elif isinstance(f, StateNot):
        _write_formula(_el(parent, "not"), f.operand)
    else:
        node = _el(parent, "and" if isinstance(f, StateAnd) else "or")
        _write_formula(node, f.left)
        _write_formula(node, f.right)


def _write_property(parent: etree._Element, p: Property) -> None:
    if isinstance(p, Never):
        node = _el(parent, "never", name=p.name)
        _write_formula(node, p.formula)
    elif isinstance(p, NeverSendAfter):
        node = _el(parent, "never-send", name=p.name, command=p.command,
                   after=" ".join(p.after), until=" ".join(p.until))
    else:
        node = _el(parent, "leads-to", name=p.name, after=p.after, after_kind=p.after_kind,
                   reach=p.reach, before=p.before)
    _write_source(node, p.source)


def _toolspecific(parent: etree._Element) -> etree._Element:
    return etree.SubElement(parent, _P + "toolspecific", tool=TOOL, version=__version__)


def _name(parent: etree._Element, text: str) -> None:
    etree.SubElement(etree.SubElement(parent, _P + "name"), _P + "text").text = text


def _write_qos(parent: etree._Element, qos: Qos | None) -> None:
    """The profile and only what the rule overrides of it (so a net reads back equal)."""
    if qos is None:
        return
    attrs = {"profile": qos.profile}
    if qos.reliability is not None:
        attrs["reliability"] = qos.reliability
    if qos.durability is not None:
        attrs["durability"] = qos.durability
    if qos.depth is not None:
        attrs["depth"] = str(qos.depth)
    _el(parent, "qos", **attrs)


def _write_graphics(parent: etree._Element, box: Box | None) -> None:
    if box is None:
        return
    graphics = etree.SubElement(parent, _P + "graphics")
    etree.SubElement(graphics, _P + "position", x=f"{box.x:.2f}", y=f"{box.y:.2f}")
    size = [min(max(v, _MIN_DIMENSION), _MAX_DIMENSION) for v in (box.width, box.height)]
    etree.SubElement(graphics, _P + "dimension", x=f"{size[0]:.1f}", y=f"{size[1]:.1f}")


def _write_final_marking(info: etree._Element, net: Net) -> None:
    """END as the net's final marking (docs/pnml-extension.md): an instance ends as soon as
    END is marked, whatever else is. ISO PNML has no final marking, so it is ours; `rulelang
    export --format pm4py` writes it as PM4Py's `<finalmarkings>` too. A `forever` net has
    none."""
    ends = [p.id for p in net.places if p.end]
    if ends and not net.forever:
        box = _el(info, "final-marking")
        for pid in ends:
            _el(box, "marked", place=pid)


def _write_net_info(parent: etree._Element, net: Net) -> None:
    info = _el(_toolspecific(parent), "net", kind=net.kind, forever=_scalar_text(net.forever),
               source_file=net.source_file)
    if net.autostart:
        info.set("autostart", "true")
    if net.doc:
        _el(info, "doc").text = net.doc
    _write_source(info, net.source)
    for e in net.events:
        node = _el(info, "event", name=e.name, topic=e.topic, type=e.type, module=e.module)
        if e.about:
            node.set("about", ".".join(e.about))
        if e.where is not None:
            _write_expr(_el(node, "where"), e.where)
        _write_qos(node, e.qos)
        for r in e.ranges:
            _el(node, "valid", path=".".join(r.path), op=r.op, bound=repr(float(r.bound)))
        _write_source(node, e.source)
    for c in net.commands:
        node = _el(info, "command", name=c.name, topic=c.topic, type=c.type, module=c.module)
        if c.motion:
            node.set("motion", c.motion)
            node.set("motion-field", ".".join(c.motion_field))
            if c.motion_range is not None:
                node.set("motion-low", repr(c.motion_range[0]))
                node.set("motion-high", repr(c.motion_range[1]))
        if c.selects:
            node.set("selects", ".".join(c.selects))
            node.set("choices", " ".join(c.choices))
        _write_qos(node, c.qos)
        _write_source(node, c.source)
    for p in net.params:
        bounds = {} if p.range is None else {"low": repr(p.range[0]), "high": repr(p.range[1])}
        _write_source(_el(info, "param", name=p.name, type=p.type,
                          default=_scalar_text(p.default), **bounds), p.source)
    for v in net.variables:
        attrs = {"name": v.name, "type": v.type, "kind": v.kind}
        if v.initial is not None:
            attrs["initial"] = _scalar_text(v.initial)
        if v.message_type:
            attrs["message_type"] = v.message_type
        if v.follows:
            attrs["follows"] = v.follows
        _write_source(_el(info, "variable", **attrs), v.source)
    if net.activation is not None:
        act = net.activation
        node = _el(info, "activation", priority=str(act.priority))
        if act.interruptible != "never":
            node.set("interruptible", act.interruptible)
        if act.by:
            node.set("by", " ".join(act.by))
        if act.atomic:
            node.set("atomic", " ".join(act.atomic))
        _write_trigger(node, act.trigger)
        _write_expr(_el(node, "timeout"), act.timeout)
        for name, value in act.args:
            _write_expr(_el(node, "arg", name=name), value)
        _write_source(node, act.source)
    for prop in net.properties:
        _write_property(info, prop)
    _write_final_marking(info, net)


def build_pnml(net: Net, layout: Mapping[str, Box] | None = None) -> etree._ElementTree:
    """The PNML document of one net (a builder: no I/O); `layout` gives the `<graphics>` of
    its places and transitions by id (rulelang.compiler.layout.positions)."""
    layout = layout or {}
    root = etree.Element(_P + "pnml", nsmap={None: PNML_NS, "rl": NS})  # type: ignore[dict-item]
    net_el = etree.SubElement(root, _P + "net", id=net.name, type=PTNET_TYPE)
    _name(net_el, net.name)
    _write_net_info(net_el, net)
    page = etree.SubElement(net_el, _P + "page", id=f"{net.name}.page")
    for p in net.places:
        el = etree.SubElement(page, _P + "place", id=p.id)
        _name(el, p.name)
        _write_graphics(el, layout.get(p.id))
        if p.initial:
            etree.SubElement(etree.SubElement(el, _P + "initialMarking"), _P + "text").text = "1"
        info = _el(_toolspecific(el), "place", end=_scalar_text(p.end))
        _write_source(info, p.source)
        _write_actions(info, "entry", p.entry)
    for t in net.transitions:
        el = etree.SubElement(page, _P + "transition", id=t.id)
        _name(el, t.name)
        _write_graphics(el, layout.get(t.id))
        info = _el(_toolspecific(el), "transition", priority=str(t.priority))
        if t.abort:
            info.set("abort", "true")
        if t.internal:
            info.set("internal", "true")
        _write_source(info, t.source)
        _write_trigger(info, t.trigger)
        _write_actions(info, "actions", t.actions)
    for t in net.transitions:
        for src in t.inputs:
            etree.SubElement(page, _P + "arc", id=arc_id(src, t.id), source=src, target=t.id)
        for dst in t.outputs:
            etree.SubElement(page, _P + "arc", id=arc_id(t.id, dst), source=t.id, target=dst)
    return etree.ElementTree(root)


def render_pnml(net: Net, layout: Mapping[str, Box] | None = None) -> bytes:
    return etree.tostring(build_pnml(net, layout), xml_declaration=True, encoding="UTF-8",
                          pretty_print=True)
