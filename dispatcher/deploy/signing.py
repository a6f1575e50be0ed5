"""Ed25519 keys and signatures (through `cryptography`): key files, key ids, signed bundles, signed requests.

One signature scheme for everything the dispatcher trusts: a bundle is trusted when its
`bundle.json` (which holds the sha256 of the manifest and the parameters; the manifest holds
the sha256 of every net file) carries a valid signature of a trusted key in `bundle.sig`; a
control request is trusted when its signature verifies over the canonical bytes of its fields
(`request_bytes`). Every signed text starts with a context string, so a signature made for one
purpose (a bundle, a run request) never verifies as another (a kill request).

Key files are PEM: the private key PKCS#8 (unencrypted, written with mode 0600), the public key
SubjectPublicKeyInfo — the same files `openssl genpkey -algorithm ed25519` and
`openssl pkey -pubout` write. A key id is the first 16 hex digits of the sha256 of the raw
32-byte public key.
"""

from __future__ import annotations

import base64
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey, Ed25519PublicKey

from rulecore.errors import RulelangError
from rulecore.pnml import PnmlError, read_limited

SIGNATURE_FILE = "bundle.sig"
BUNDLE_CONTEXT = b"rulelang-bundle-v1\0"
REQUEST_CONTEXT = b"rulelang-request-v1\0"
MAX_KEY_FILE_BYTES = 16 * 1024
MAX_SIGNATURE_FILE_BYTES = 4 * 1024
# The fields a request's signature does not cover (the signature itself).
UNSIGNED_FIELDS = frozenset({"signature"})


class SigningError(RulelangError):
    """A key or signature that cannot be read, made or verified; the text says why."""


@dataclass(frozen=True, slots=True)
class PublicKey:
    key_id: str
    key: Ed25519PublicKey
    source: str  # where it came from (a file name), for messages


def key_id_of(key: Ed25519PublicKey) -> str:
    raw = key.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    return hashlib.sha256(raw).hexdigest()[:16]


def read_small(path: Path, limit: int) -> bytes:
    """A regular file's bytes, at most `limit` (rulecore's bounded reader: a FIFO or a device
    is refused without blocking); every failure is a SigningError."""
    try:
        return read_limited(path, limit)
    except PnmlError as exc:
        raise SigningError(f"{str(path)!r}: {exc.message}") from None
    except OSError as exc:
        raise SigningError(f"cannot read {str(path)!r}: {exc.strerror or exc}") from None


# --------------------------------------------------------------------------- key files


def generate(private_path: Path, public_path: Path) -> PublicKey:
    """A new key pair; the private key file is created with mode 0600 and never overwritten."""
    key = Ed25519PrivateKey.generate()
    pem = key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                            serialization.NoEncryption())
    pub = key.public_key().public_bytes(serialization.Encoding.PEM,
                                        serialization.PublicFormat.SubjectPublicKeyInfo)
    try:
        fd = os.open(private_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise SigningError(f"{str(private_path)!r} exists; not overwriting a key") from None
    except OSError as exc:
        raise SigningError(f"cannot write {str(private_path)!r}: {exc.strerror}") from None
    with os.fdopen(fd, "wb") as fh:
        fh.write(pem)
    public_path.write_bytes(pub)
    return PublicKey(key_id_of(key.public_key()), key.public_key(), str(public_path))


def load_private(path: str | Path) -> Ed25519PrivateKey:
    data = read_small(Path(path), MAX_KEY_FILE_BYTES)
    try:
        key = serialization.load_pem_private_key(data, password=None)
    except (ValueError, TypeError) as exc:
        raise SigningError(f"{str(path)!r} is not an unencrypted PEM private key ({exc})") from None
    if not isinstance(key, Ed25519PrivateKey):
        raise SigningError(f"{str(path)!r} is not an Ed25519 key")
    return key


def load_public(path: str | Path) -> PublicKey:
    """A public key file (a private key file is accepted too: its public half is used)."""
    data = read_small(Path(path), MAX_KEY_FILE_BYTES)
    key: Any
    try:
        key = serialization.load_pem_public_key(data)
    except (ValueError, TypeError):
        try:
            key = serialization.load_pem_private_key(data, password=None).public_key()
        except (ValueError, TypeError) as exc:
            raise SigningError(f"{str(path)!r} is not a PEM Ed25519 key ({exc})") from None
    if not isinstance(key, Ed25519PublicKey):
        raise SigningError(f"{str(path)!r} is not an Ed25519 key")
    return PublicKey(key_id_of(key), key, str(path))


def load_keyring(paths: list[str]) -> dict[str, PublicKey]:
    """Public keys by key id, from files or folders of `*.pub` files."""
    ring: dict[str, PublicKey] = {}
    for p in paths:
        path = Path(p)
        files = sorted(path.glob("*.pub")) if path.is_dir() else [path]
        if not files:
            raise SigningError(f"{p!r} holds no *.pub key files")
        for f in files:
            k = load_public(f)
            ring[k.key_id] = k
    return ring


# --------------------------------------------------------------------------- bundles


def sign_bundle(info_bytes: bytes, key: Ed25519PrivateKey) -> bytes:
    """The content of `bundle.sig` for the exact bytes of `bundle.json`."""
    sig = key.sign(BUNDLE_CONTEXT + info_bytes)
    doc = {"format": 1, "key_id": key_id_of(key.public_key()),
           "signature": base64.b64encode(sig).decode()}
    return json.dumps(doc, indent=2).encode()


def verify_bundle(info_bytes: bytes, sig_bytes: bytes, keys: dict[str, PublicKey]) -> str:
    """The key id that signed `bundle.json`; raises SigningError when no trusted key did."""
    try:
        doc = json.loads(sig_bytes.decode("utf-8"))
        key_id, sig = str(doc["key_id"]), base64.b64decode(str(doc["signature"]), validate=True)
    except (UnicodeDecodeError, ValueError, KeyError, TypeError):
        raise SigningError(f"{SIGNATURE_FILE} is not a rulelang signature file") from None
    key = keys.get(key_id)
    if key is None:
        raise SigningError(f"the bundle is signed by key {key_id[:16]!r}, which is not trusted")
    try:
        key.key.verify(sig, BUNDLE_CONTEXT + info_bytes)
    except InvalidSignature:
        raise SigningError(f"the bundle's signature (key {key_id}) does not verify: the "
                           "bundle was changed after it was signed") from None
    return key_id


# --------------------------------------------------------------------------- requests


def request_bytes(topic: str, fields: dict[str, Any]) -> bytes:
    """What a request's signature covers: the topic and every field but the signature, as
    canonical JSON (sorted keys, no spaces). Fields at their default ("", 0, false, empty)
    are left out, so the sender's partial fields and the receiver's full message agree."""
    body = {k: v for k, v in fields.items()
            if k not in UNSIGNED_FIELDS and v not in ("", 0, False, None, [], {}, b"")}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
                      default=_plain)
    return REQUEST_CONTEXT + topic.encode() + b"\0" + text.encode()


def _plain(value: Any) -> Any:
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (tuple, set)):
        return list(value)
    raise TypeError(f"cannot sign a {type(value).__name__}")


def sign_request(topic: str, fields: dict[str, Any], key: Ed25519PrivateKey,
                 stamp_ns: int) -> dict[str, Any]:
    """The request's fields with key_id, stamp_ns and signature filled in."""
    out = dict(fields)
    out["key_id"] = key_id_of(key.public_key())
    out["stamp_ns"] = int(stamp_ns)
    out["signature"] = list(key.sign(request_bytes(topic, out)))
    return out


def verify_request(topic: str, fields: dict[str, Any], keys: dict[str, PublicKey]) -> str:
    """The key id whose valid signature the request carries; raises SigningError."""
    key_id = str(fields.get("key_id", ""))
    if not key_id:
        raise SigningError("the request is not signed")
    key = keys.get(key_id)
    if key is None:
        raise SigningError(f"key {key_id[:16]!r} is not in the policy")
    sig = fields.get("signature", b"")
    try:
        raw = bytes(sig)
    except (TypeError, ValueError):
        raise SigningError("the signature is not bytes") from None
    try:
        key.key.verify(raw, request_bytes(topic, fields))
    except (InvalidSignature, TypeError, ValueError):
        raise SigningError(f"the signature of key {key_id} does not verify") from None
    return key_id
