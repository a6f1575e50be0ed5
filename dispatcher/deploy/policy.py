"""Who may run, kill or reload what: the request policy and its check (signature, replay, grant); pure, no ROS.

A policy file (YAML, a node parameter) names the clients the dispatcher listens to::

    replay_window: 30          # seconds a request's stamp may differ from the dispatcher's clock
    clients:
      gui:                     # the owner of everything this client runs
        key: keys/gui.pub      # its public key (relative to the policy file)
        priority: 10           # the priority of its runs and kills
        run: [selector]        # nets it may run; "*": every net but the protected ones
        kill: ["*"]            # nets it may kill;  "*": every net but the protected ones
        reload: false          # whether it may ask for a reload
      deployer: {key: keys/deployer.pub, reload: true}

Owner and priority of an authorised request come from here, never from the request. The
protected nets (the bundle's start tasks and its selector, which keep the executive alive) are
never covered by "*": a client may run or kill them only when the policy names them.

Every request carries a key id, a stamp (nanoseconds of the requester's wall clock) and an
Ed25519 signature over all its fields (`signing.request_bytes`). `RequestGuard.check` refuses,
with a reason: an unsigned request, an unknown key, a bad signature, a stamp outside the window
or not newer than the last one accepted from that key (a replayed or reordered request), and
whatever the policy does not grant. The newest stamps outlive the process: a dispatcher starts
with those its predecessors' logs recorded as accepted (`RequestGuard.remember`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from dispatcher.deploy.bundle import Trust
from dispatcher.deploy.signing import (
    PublicKey,
    SigningError,
    load_keyring,
    load_public,
    read_small,
    verify_request,
)
from rulecore.errors import RulelangError
from rulecore.manifest import MANIFEST

Action = Literal["run", "kill", "reload"]
MAX_POLICY_BYTES = 256 * 1024
DEFAULT_WINDOW_S = 30.0
ANY = "*"
MAX_OWNER = 64


class PolicyError(RulelangError):
    """A policy file that cannot be used; the text says why."""


class Refused(RulelangError):
    """A request the dispatcher does not carry out; the text is the reason (logged, dropped)."""


@dataclass(frozen=True, slots=True)
class Client:
    name: str
    key: PublicKey
    priority: int = 0
    run: frozenset[str] = frozenset()
    kill: frozenset[str] = frozenset()
    reload: bool = False


@dataclass(frozen=True, slots=True)
class Grant:
    """An authorised request: who it is (the owner) and at which priority, from the policy."""

    owner: str
    priority: int
    key_id: str


@dataclass
class Policy:
    clients: dict[str, Client] = field(default_factory=dict)  # by key id
    window_s: float = DEFAULT_WINDOW_S

    def allows(self, client: Client, action: Action, net: str, protected: frozenset[str]) -> bool:
        if action == "reload":
            return client.reload
        names = client.run if action == "run" else client.kill
        return net in names or (ANY in names and net not in protected)


def _names(value: Any, where: str) -> frozenset[str]:
    if value is None:
        return frozenset()
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise PolicyError(f"{where} must be a list of net names (or \"*\")")
    return frozenset(value)


def load_policy(path: str | Path) -> Policy:
    """Read and check a policy file (keys are read relative to it)."""
    p = Path(path)
    try:
        raw = yaml.safe_load(read_small(p, MAX_POLICY_BYTES).decode("utf-8"))
    except SigningError as exc:
        raise PolicyError(str(exc)) from None
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise PolicyError(f"policy {str(p)!r} is not YAML: {exc}") from None
    if not isinstance(raw, dict) or not isinstance(raw.get("clients", {}), dict):
        raise PolicyError(f"policy {str(p)!r} must be a mapping with `clients: {{name: ...}}`")
    window = raw.get("replay_window", DEFAULT_WINDOW_S)
    if not isinstance(window, (int, float)) or isinstance(window, bool) or window <= 0:
        raise PolicyError(f"policy {str(p)!r}: replay_window must be a positive number")
    policy = Policy(window_s=float(window))
    for name, spec in (raw.get("clients") or {}).items():
        where = f"policy {str(p)!r}, client {name!r}"
        if not isinstance(name, str) or not name or not isinstance(spec, dict):
            raise PolicyError(f"{where}: a client is `name: {{key: FILE, ...}}`")
        unknown = set(spec) - {"key", "priority", "run", "kill", "reload"}
        if unknown:
            raise PolicyError(f"{where}: unknown entries {', '.join(sorted(map(str, unknown)))}")
        if not isinstance(spec.get("key"), str):
            raise PolicyError(f"{where}: `key` (a public key file) is missing")
        prio = spec.get("priority", 0)
        if not isinstance(prio, int) or isinstance(prio, bool):
            raise PolicyError(f"{where}: priority must be an integer")
        if not isinstance(spec.get("reload", False), bool):
            raise PolicyError(f"{where}: reload must be true or false")
        try:
            key = load_public(p.parent / spec["key"])
        except SigningError as exc:
            raise PolicyError(f"{where}: {exc}") from None
        if key.key_id in policy.clients:
            raise PolicyError(f"{where}: its key is also {policy.clients[key.key_id].name!r}'s")
        policy.clients[key.key_id] = Client(name, key, prio, _names(spec.get("run"), where),
                                            _names(spec.get("kill"), where),
                                            bool(spec.get("reload", False)))
    return policy


class RequestGuard:
    """The check every control request passes before the engine sees it. Keeps, per key, the
    newest stamp accepted, so a request is carried out at most once."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.last_stamp: dict[str, int] = {}

    def check(self, action: Action, topic: str, fields: dict[str, Any], net: str,
              protected: frozenset[str], now_ns: int) -> Grant:
        keys = {k: c.key for k, c in self.policy.clients.items()}
        try:
            key_id = verify_request(topic, fields, keys)
        except SigningError as exc:
            raise Refused(f"{action} refused: {exc}") from None
        client = self.policy.clients[key_id]
        stamp = int(fields.get("stamp_ns", 0))
        skew = abs(now_ns - stamp) / 1e9
        if skew > self.policy.window_s:
            raise Refused(f"{action} refused: the request of {client.name!r} is stamped "
                          f"{skew:.0f} s away from the dispatcher's clock (window "
                          f"{self.policy.window_s:g} s): replayed or a wrong clock")
        if stamp <= self.last_stamp.get(key_id, -1):
            raise Refused(f"{action} refused: {client.name!r} sent this request (or a newer "
                          "one) already: a replay")
        if not self.policy.allows(client, action, net, protected):
            what = "reload bundles" if action == "reload" else f"{action} {net!r}"
            raise Refused(f"{action} refused: the policy does not let {client.name!r} {what}")
        self.last_stamp[key_id] = stamp
        return Grant(client.name, client.priority, key_id)

    def remember(self, stamps: dict[str, int]) -> int:
        """Take the newest stamps a predecessor accepted (rebuilt from its log at start-up),
        so a request replayed across a restart is refused as a replay; returns how many of
        this policy's keys it raised."""
        raised = 0
        for key_id, stamp in stamps.items():
            if key_id in self.policy.clients and stamp > self.last_stamp.get(key_id, -1):
                self.last_stamp[key_id] = stamp
                raised += 1
        return raised


# --------------------------------------------------------------------------- the gatekeeper


@dataclass(frozen=True, slots=True)
class Authorised:
    """A request the dispatcher carries out, with the owner and priority it runs under."""

    owner: str
    priority: int
    key_id: str


class Gatekeeper:
    """The dispatcher's security settings in one place: which bundles it loads (`trust`) and
    which requests it carries out (`guard`). `dev` (development mode) checks nothing: unsigned
    bundles from anywhere, unsigned requests with the owner and priority they claim."""

    def __init__(self, trust: Trust | None, guard: RequestGuard | None, dev: bool,
                 wall_ns: Callable[[], int] = time.time_ns) -> None:
        self.trust, self.guard, self.dev, self.wall_ns = trust, guard, dev, wall_ns

    @classmethod
    def from_params(cls, nets: str, trusted_keys: str, bundle_root: str, policy: str,
                    dev: bool) -> Gatekeeper:
        """Raises PolicyError (with the text for the user) when the settings do not fit."""
        if dev:
            return cls(None, RequestGuard(load_policy(policy)) if policy else None, True)
        keys = [k.strip() for k in trusted_keys.split(",") if k.strip()]
        if not keys:
            raise PolicyError("no trusted keys: start the dispatcher with trusted_keys:=FILE "
                              "(the public key that signs bundles, `rulelang keys generate`), "
                              "or with insecure_dev_mode:=true for development only")
        try:
            ring = load_keyring(keys)
        except SigningError as exc:
            raise PolicyError(f"trusted_keys: {exc}") from None
        root = Path(bundle_root or nets)
        if root.name == MANIFEST:
            root = root.parent
        return cls(Trust(ring, root), RequestGuard(load_policy(policy)) if policy else None,
                   False)

    def describe(self) -> str:
        if self.dev:
            return "INSECURE DEVELOPMENT MODE: unsigned bundles and requests are accepted"
        assert self.trust is not None
        clients = len(self.guard.policy.clients) if self.guard else 0
        return (f"bundles signed by {', '.join(sorted(self.trust.keys))} from "
                f"{self.trust.root}; requests from {clients} policy clients")

    def authorise(self, action: Action, topic: str, fields: dict[str, Any], net: str,
                  protected: frozenset[str]) -> Authorised:
        """Who a request runs as; raises Refused with the reason."""
        if self.guard is None:
            if self.dev:
                return Authorised(str(fields.get("owner", "") or "host")[:MAX_OWNER],
                                  int(fields.get("priority", 0)), "")
            raise Refused(f"{action} refused: this dispatcher has no policy (policy:=FILE), "
                          "so it takes no requests")
        try:
            grant = self.guard.check(action, topic, fields, net, protected, self.wall_ns())
        except Refused:
            if not self.dev:
                raise
            # Development mode with a policy: a signed request still gets its grant, an
            # unsigned one runs as it claims.
            return Authorised(str(fields.get("owner", "") or "host")[:MAX_OWNER],
                              int(fields.get("priority", 0)), "")
        return Authorised(grant.owner, grant.priority, grant.key_id)
