"""Every diagnostic text of the project, keyed by its stable code.

A stage never writes a message inline: it calls `make(code, span, **values)`. Codes are part
of the interface (tests, CI annotations, suppressions), so they never change meaning.
"""

from __future__ import annotations

from typing import Any, Literal

from rulecore.diagnostics import Diagnostic, Severity, Span

# ---- the codes, as a type: mypy refuses a misspelt code at a `make()` call site;
# tests/test_diagnostics.py checks that these are exactly the codes of MESSAGES (which stays
# keyed by str: readers such as SARIF look codes up by the name a diagnostic carries). A new
# diagnostic adds its code here and its text below.
Code = Literal[
    "syntax-error", "unterminated-string", "bad-character", "import-not-found",
    "import-cycle", "duplicate-name", "unknown-event", "unknown-command", "unknown-state",
    "unknown-name", "unknown-timer", "unknown-net", "unknown-function", "unknown-field",
    "unknown-message-type", "bad-msg-file", "bad-message-type", "bad-topic", "bad-qos",
    "bad-motion", "motion-not-arbitrated", "finally-sends-motion", "one-behaviour-per-file",
    "file-name-mismatch", "no-states", "missing-end", "forever-with-end",
    "system-property-kind", "finally-on-forever", "end-is-reserved", "activation-on-task",
    "no-activation", "self-run", "autostart-on-behaviour", "interrupt-on-task",
    "interrupt-by-unknown", "uninterruptible-without-interrupt", "about-not-a-field",
    "timer-never-started", "duration-not-positive", "timer-not-running", "bad-valid-range",
    "type-mismatch", "guard-not-bool", "bad-arity", "bad-param-value", "bad-param-range",
    "field-on-scalar", "assign-type", "expression-too-deep", "io-error", "no-rules",
    "layout-failed", "generated-stale", "not-1-safe", "deadlock", "no-termination",
    "no-home-marking", "immediate-livelock", "shadowed-transition", "dead-transition",
    "unreachable-place", "state-space-limit", "layout-fallback", "state-space-reduced",
    "guard-never-true", "system-property-violated", "system-state-limit", "scenario-written",
    "scenario-not-written", "tokens-at-end", "conflicts-unchecked", "no-end-place",
    "conflict", "property-violated", "property-unknown", "property-vacuous",
    "timer-without-timeout", "ended-never-run", "unbound-event", "unbound-command",
    "unused-event", "unused-command", "binding", "binding-unchecked", "unreadable-net",
    "two-behaviours-commanding", "net-never-started", "element-not-matched",
    "command-reads-any-element", "manoeuvre-ignores-abort", "no-input",
    "unknown-element-kind", "unknown-monitor", "reading-without-about", "activation-shadowed",
    "stay-in-join", "selects-not-a-field", "monitor-without-command", "manifest-unreadable",
    "net-rejected", "net-hash-mismatch", "net-not-loaded", "start-not-loaded",
    "scenario-invalid", "world-invalid", "world-network-rejected", "world-traffic-rejected",
    "world-unreachable", "world-no-elements", "world-junction-unclassified",
    "world-junction-no-element", "world-kind-unhandled", "world-signal-long-red",
]

# code -> (severity, message template, help template or None)
MESSAGES: dict[str, tuple[Severity, str, str | None]] = {
    # ---- the language: syntax
    "syntax-error": ("error", "unexpected {found}", "expected {expected}"),
    "unterminated-string": ("error", "string is not closed before the end of the line",
                            "close it with a double quote"),
    "bad-character": ("error", "unexpected character {found!r}", None),
    # ---- the language: names and structure
    "import-not-found": ("error", "cannot import {name!r}: no file {file!r}",
                         "imports name a file beside the rule, without its .rl suffix"),
    "import-cycle": ("error", "import cycle through {name!r}", None),
    "duplicate-name": ("error", "{what} {name!r} is declared twice", "the first is at {first}"),
    "unknown-event": ("error", "unknown event {name!r}", "{hint}"),
    "unknown-command": ("error", "unknown command {name!r}", "{hint}"),
    "unknown-state": ("error", "unknown state {name!r}", "{hint}"),
    "unknown-name": ("error", "unknown name {name!r}", "{hint}"),
    "unknown-timer": ("error", "timer {name!r} is never started in this behaviour", "{hint}"),
    "unknown-net": ("error", "no behaviour or task named {name!r}", "{hint}"),
    "unknown-function": ("error", "unknown function {name!r}", "{hint}"),
    "unknown-field": ("error", "{type} has no field {field!r}", "{hint}"),
    "unknown-message-type": ("warning", "message type {type!r} is not known here; its fields "
                             "are not checked", "declare its package with `messages from`"),
    "bad-msg-file": ("error", "cannot read message definition: {problem}", None),
    "bad-message-type": ("error", "{type!r} is not a ROS 2 message type name",
                         "write it as package/msg/Type"),
    "bad-topic": ("error", "{topic!r} is not a valid ROS 2 topic name", "{hint}"),
    "bad-qos": ("error", "{what}", "{hint}"),
    # ---- concurrent behaviours: motion arbitration (docs/language.md)
    "bad-motion": ("error", "command {command!r}: {problem}", "{hint}"),
    "motion-not-arbitrated": ("error", "{owner!r} sends {command!r} on {topic}, the topic of the "
                              "arbitrated motion command {motion!r}, without its `motion` role: "
                              "it could override another behaviour's stop",
                              "send {motion!r} instead, or declare the command `motion ...`"),
    "finally-sends-motion": ("warning", "the finally of {owner!r} sends the motion command "
                             "{command!r}: a behaviour's motion request ends with it, so it "
                             "has no effect", "leave motion to the behaviours still running; "
                             "the arbiter restores the default when this one ends"),
    "one-behaviour-per-file": ("error", "a file holds one behaviour or task; {name!r} is the "
                               "second one here", "move it to a file of its own"),
    "file-name-mismatch": ("error", "behaviour {name!r} is in file {file!r}",
                           "name the file {expected!r}, one behaviour per file"),
    "no-states": ("error", "behaviour {name!r} has no states", None),
    "missing-end": ("error", "behaviour {name!r} never reaches END",
                    "add a transition `-> END`, or declare the net `forever`"),
    "forever-with-end": ("error", "{name!r} is declared forever but has transitions to END",
                         None),
    "system-property-kind": ("error", "property {name!r} is in an interface, so it speaks of the "
                             "whole executive: only `never send COMMAND after EVENTS until "
                             "EVENTS` is supported there", "state properties go in the "
                             "behaviour or task whose states they name"),
    "finally-on-forever": ("error", "{name!r} is declared forever, so its `finally` never runs",
                           None),
    "end-is-reserved": ("error", "END is the end place and cannot be declared as a state", None),
    "activation-on-task": ("error", "a task cannot have an activation; only behaviours are "
                           "started by the selector", "write `behaviour` instead of `task`"),
    "no-activation": ("error", "behaviour {name!r} has no activation, so the selector can "
                      "never start it", "add `activate on EVENT when ...`, or make it a task"),
    "self-run": ("error", "{name!r} runs itself", None),
    "autostart-on-behaviour": ("error", "a behaviour cannot be `autostart`: the selector starts "
                               "it when its situation comes up", "write `task` instead"),
    "interrupt-on-task": ("error", "a task is not run by the selector, so it cannot be "
                          "interrupted by a behaviour", "only behaviours take `interruptible`"),
    "interrupt-by-unknown": ("error", "{name!r} is not a behaviour the selector starts",
                             "{hint}"),
    "uninterruptible-without-interrupt": ("warning", "`uninterruptible in` has no effect: "
                                          "{name!r} is never interrupted",
                                          "add `interruptible by priority` or by name"),
    "about-not-a-field": ("error", "`about {field}`: {type} has no such field", "{hint}"),
    "timer-never-started": ("warning", "a transition waits for timer {name!r}, which is never "
                            "started", None),
    "duration-not-positive": ("error", "{what} waits {value:g} s ({origin}): a duration "
                              "must be a positive number of seconds",
                              "give it more than 0 s{also}"),
    "timer-not-running": ("error", "state {state!r} waits for timer {timer!r}, which cannot be "
                          "running there: {why}", "start the timer in this state's entry, or "
                          "in the transition that leads here"),
    "bad-valid-range": ("error", "invalid range `{range}`: {problem}",
                        "write a field's valid values as `valid FIELD >= NUMBER`"),
    # ---- the language: types
    "type-mismatch": ("error", "{op} needs {expected}, got {got}", "{hint}"),
    "guard-not-bool": ("error", "a condition must be true or false, this is {got}", None),
    "bad-arity": ("error", "{name}() takes {expected} arguments, got {got}", None),
    "bad-param-value": ("error", "parameter {name!r}: {problem}", None),
    "bad-param-range": ("error", "invalid range `{range}` of parameter {name!r}: {problem}",
                        "write `param NAME = DEFAULT in LOW..HIGH`: numbers, LOW <= DEFAULT "
                        "<= HIGH (both included)"),
    "field-on-scalar": ("error", "{name!r} is a {type}, it has no fields", None),
    "assign-type": ("error", "{target} is {expected}, cannot take {got}", None),
    "expression-too-deep": ("error", "expression nested more than {limit} levels deep",
                            "split it: compute parts into parameters or variables"),
    # ---- compile driver / I/O
    "io-error": ("error", "{message}", None),
    "no-rules": ("error", "no rule files (*.rl) in this folder", None),
    "layout-failed": ("error", "the nets cannot be laid out: {reason}",
                      "their PNML <graphics> come from the Graphviz layout of their diagrams: "
                      "install the project (it brings graphviz-pure) or set RULELANG_DOT"),
    "generated-stale": ("error", "not what the rules compile to ({why})",
                        "run `rulelang compile {rules} -o {out}` and commit the result"),
    # ---- checker (rulelang check): the state space
    "not-1-safe": ("error", "firing {transition!r} puts a second token in place {place!r}",
                   "nets must be binary: at most one token per place"),
    "deadlock": ("error", "the net can get stuck in marking {marking}: no transition is "
                 "enabled and END is not marked", "give this state a way out (a timeout, or a "
                 "transition towards END)"),
    "no-termination": ("error", "from marking {marking} the net can never reach END",
                       "add a way out of this loop towards END, or declare the net `forever`"),
    "no-home-marking": ("error", "from marking {marking} this forever net can never return to "
                        "its waiting state {home}", None),
    "immediate-livelock": ("error", "immediate transitions without a guard loop for ever: "
                           "{loop}", "give one of them a trigger or a guard"),
    "shadowed-transition": ("warning", "transition {name!r} never gets its turn: wherever it is "
                            "enabled, an immediate transition without a guard takes its token "
                            "first", "guard the immediate transition, or remove this one"),
    "dead-transition": ("error", "transition {name!r} can never fire: it is enabled in no "
                        "reachable marking", None),
    "unreachable-place": ("error", "place {name!r} is marked in no reachable marking", None),
    "state-space-limit": ("error", "the state space of {name!r} has more than {limit} markings; "
                          "it was not fully checked", "raise the limit with --max-markings"),
    # issue 23 (helper C): a compile without a working layout engine still writes the nets
    "layout-fallback": ("warning", "the layout engine failed ({reason}): the nets were laid "
                        "out in layers instead, so their PNML <graphics> differ from a compile "
                        "with the engine", "install the project (it brings graphviz-pure) or "
                        "set RULELANG_DOT"),
    # issue 23 (helper C): a partial exploration whose every finding reduced spaces decided
    "state-space-reduced": ("note", "the state space of {name!r} has more than {limit} "
                            "markings; every analysis was decided on reduced state spaces "
                            "(stubborn sets)", None),
    "guard-never-true": ("error", "transition {name!r} can never fire: no values make its "
                         "guard (with its event's filter) true", "the conditions contradict "
                         "each other; fix the comparison"),
    "system-property-violated": ("error", "system property {name!r} fails: {why}",
                                 "the witness is net/transition firings across the nets; the "
                                 "notes tell the steps from outside (messages, timeouts)"),
    "system-state-limit": ("error", "the composed system has more than {limit} states, or "
                           "more instances at once than the model follows; it was not fully "
                           "checked", None),
    "scenario-written": ("note", "the counterexample of {name!r} is written here",
                         "`rulelang simulate NETS {file}` replays it to the violation"),
    "scenario-not-written": ("note", "no scenario for the counterexample of {name!r}: {why}",
                             None),
    "tokens-at-end": ("error", "END is reached in marking {marking} with {places} still marked: "
                      "the instance ends there and drops those tokens",
                      "join the branches of the fork before END (`from a, b on ...`)"),
    "conflicts-unchecked": ("note", "conflicts of {name!r} were not checked: {states} reachable "
                            "markings, more than the {limit} the conflict scan visits", None),
    "no-end-place": ("note", "net {name!r} has no place named END; termination is not checked",
                     None),
    "conflict": ("warning", "{first!r} and {second!r} both fire on {trigger}, take the token of "
                 "{place!r}, have one priority and guards that can both be true",
                 "which one fires depends on declaration order: give one a priority or make "
                 "the guards exclusive"),
    "property-violated": ("error", "property {name!r} fails: {why}", None),
    "property-unknown": ("error", "property {name!r} names an unknown {what} {item!r}", None),
    "property-vacuous": ("note", "property {name!r} cannot fail: this net never {what} "
                         "{item}", "check that the property names what the rule does"),
    # ---- checker: structure and bindings
    "timer-without-timeout": ("warning", "timer {name!r} is started but no transition waits "
                              "for its timeout", "remove the timer or add a timeout transition"),
    "ended-never-run": ("warning", "transition {transition!r} waits for the END of {subnet!r}, "
                        "which this net never runs", None),
    "unbound-event": ("error", "{what} uses event {event!r}, which has no binding",
                      "declare the event with its topic and type"),
    "unbound-command": ("error", "{what} publishes command {command!r}, which has no binding",
                        "declare the command with its topic and type"),
    "unused-event": ("warning", "event {name!r} is declared but nothing uses it", None),
    "unused-command": ("warning", "command {name!r} is declared but never published", None),
    "binding": ("error", "{what}", None),
    "binding-unchecked": ("note", "message package {package!r} is not known here (not a "
                          "standard Jazzy package, not in an installed prefix); the fields of "
                          "its types are not checked", "check the rules with the nets (their "
                          "interface names its `messages from` folder), or run in the "
                          "project's environment (see the Makefile)"),
    "unreadable-net": ("error", "cannot be checked: {message}", None),
    # ---- checker: driving semantics (rulelang/analysis/driving.py)
    "two-behaviours-commanding": ("error", "after {transition!r} both {first!r} and {second!r} "
                                  "are running: two behaviours command the car at once",
                                  "an interruption must kill the running behaviour before it "
                                  "starts the next one"),
    "net-never-started": ("warning", "{kind} {name!r} is never started: it is not `autostart`, "
                          "no net runs it and the selector does not activate it",
                          "add `autostart`, run it from another net, or remove it"),
    "element-not-matched": ("error", "transition {transition!r} reacts to {event!r} without "
                            "checking that it is about this behaviour's element",
                            "compare {event}.{about} with {input}.{key} (the compiler does "
                            "it for every event declared `about` a field)"),
    "command-reads-any-element": ("warning", "{command}.{field} is sent from {event!r}, the "
                                  "latest report about any element, not about this "
                                  "behaviour's own", "send {input}.{path}: it follows this "
                                  "behaviour's element"),
    "manoeuvre-ignores-abort": ("error", "state {state!r} ignores {event!r}, which state "
                                "{other!r} treats as an abort ({transition!r})",
                                "handle it here too: `abort on {event} ... -> ...`"),
    "no-input": ("error", "no rule files (*.rl) or nets (*.pnml) here", None),
    # ---- declared element kinds and monitors, element identity (issue 21)
    "unknown-element-kind": ("error", "element kind {name!r} is not declared in the interface "
                             "(`element kind {name}`)", "{hint}"),
    "unknown-monitor": ("error", "{command!r} names monitor {name!r}, which is not declared in "
                        "the interface (`monitor {name} answers EVENT, ...`)", "{hint}"),
    "reading-without-about": ("error", "{name!r} is activated for one element but hears "
                              "{event!r}, which does not say which element it is about: a "
                              "report about any element would decide for this one",
                              "declare the event `about FIELD` (the field naming its element) "
                              "in the interface, at {decl}"),
    "activation-shadowed": ("warning", "{low!r} does not start on a {event} report that also "
                            "starts {high!r}{why}", "make the activations exclusive (a "
                            "different kind or distance), or give one a different event"),
    "stay-in-join": ("error", "`stay` keeps one state marked; a join leaves several",
                     "write the join with `-> TARGETS`, or a `stay` clause in each state"),
    "selects-not-a-field": ("error", "`selects {field}`: {type} has no such string field",
                            "{hint}"),
    "monitor-without-command": ("error", "monitor {name!r} is declared but no command "
                                "`selects` a monitor", "declare the request command with "
                                "`selects FIELD`, the field naming the monitor"),
    # ---- dispatcher: loading compiled nets, scenarios (dispatcher/deploy/loader.py, scenario.py)
    "manifest-unreadable": ("error", "cannot load the nets here: {reason}",
                            "run `rulelang compile rules -o {dir}` to write them"),
    "net-rejected": ("error", "the net file is rejected: {reason}",
                     "the other nets are loaded without it; recompile the rules"),
    "net-hash-mismatch": ("error", "the net file is not the one the manifest lists "
                          "(sha256 {actual}, expected {expected})",
                          "the file was changed after compiling; recompile the rules"),
    "net-not-loaded": ("warning", "{name!r} {what} {other!r}, which is not loaded",
                       "that run will fail while the rest keeps running"),
    "start-not-loaded": ("error", "start net {name!r} is not loaded", None),
    "scenario-invalid": ("error", "not a usable scenario: {reason}", None),
    # ---- closed-loop driving (dispatcher.sim.sumo)
    "world-invalid": ("error", "{reason}", "{hint}"),
    "world-network-rejected": ("error", "SUMO rejects the network: {reason}", "{hint}"),
    "world-traffic-rejected": ("error", "SUMO rejects the traffic: {reason}", "{hint}"),
    "world-unreachable": ("error", "destination edge {to!r} cannot be reached from {frm!r} "
                          "by car", "{hint}"),
    "world-no-elements": ("note", "the route passes no regulatory element: the car only "
                          "follows its path", None),
    # ---- closed-loop driving: what the map cannot say about a route (issue 19, helper A)
    "world-junction-unclassified": ("warning", "junction {junction!r} (SUMO type {type}, "
                                    "the route's link state {state!r}) matches no rule of "
                                    "the kinds table: no element is reported there",
                                    "add a rule to the world's `kinds:` (docs/drive.md, "
                                    "\"Element kinds\")"),
    "world-junction-no-element": ("warning", "the route must give way at junction "
                                  "{junction!r} (SUMO type {type}, link state {state!r}), "
                                  "but the kinds table names no element there",
                                  "a `kinds:` rule with kind none matches it; name a kind"),
    "world-kind-unhandled": ("warning", "no behaviour of the nets handles element kind "
                             "{kind!r} ({count} on the route, e.g. SUMO {sumo_id!r}): the "
                             "executive is told about it and nothing starts",
                             "a behaviour whose activation names the kind, or a `fallback:` "
                             "for it in the world's `kinds:`"),
    "world-signal-long-red": ("warning", "signal {tls!r} keeps the route's link {link} red "
                              "for {seconds} s at a stretch (more than {limit} s)",
                              "the network's signal program may be made for a game or a "
                              "test; check it before blaming the rules"),
}


def known(code: str) -> Code:
    """A code computed at run time (a finding's kind, a table of codes), as the type `make`
    takes: KeyError for a code without a text, as `make` would raise."""
    if code not in MESSAGES:
        raise KeyError(code)
    return code  # type: ignore[return-value]  # checked against MESSAGES just above


def make(code: Code, span: Span | None = None, *, net: str | None = None,
         element: str | None = None, witness: tuple[str, ...] | None = None,
         notes: tuple[str, ...] = (), **values: Any) -> Diagnostic:
    """Build the diagnostic `code` with its message filled in from `values`. Without a span,
    the file, path or folder the values name is where the diagnostic points (its location,
    rendered first), so a text does not name it again: it would read twice."""
    severity, text, help_text = MESSAGES[code]
    where = next((v for k in ("file", "path", "dir") if isinstance(v := values.get(k), str)
                  and v), None) if span is None else None
    # A help that is only a computed hint is left out when there is no hint.
    hint_only = help_text == "{hint}" and not values.get("hint")
    help_str = help_text.format(**values) if help_text and not hint_only else None
    return Diagnostic(code=code, severity=severity, message=text.format(**values), span=span,
                      help=help_str or None, net=net, element=element, witness=witness,
                      notes=notes, file=where)


def hint_for(name: str, candidates: list[str] | set[str] | tuple[str, ...], what: str) -> str:
    """A did-you-mean hint, or the list of what there is."""
    from rulecore.diagnostics import did_you_mean

    close = did_you_mean(name, candidates)
    if close:
        return f"did you mean {close!r}?"
    names = sorted(set(candidates))
    if not names:
        return f"no {what} is declared"
    shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
    return f"known {what}: {shown}"
