"""Deployment bundles: what `rulelang deploy` writes into the folder a dispatcher reads.

Layout of a target folder::

    TARGET/
      current -> bundles/<version>        # a symlink, swapped atomically
      bundles/<version>/
        manifest.json  *.pnml             # the compiled nets, as the compiler wrote them
        params.yaml                       # parameter overrides {net: {param: value}}
        bundle.json                       # version, compiler, hashes, when and from where
        bundle.sig                        # Ed25519 signature of bundle.json (signing.py)

A bundle is written into `bundles/.tmp-*`, fsync'ed, renamed to `bundles/<version>`, and only
then does `current` move (a new symlink renamed over the old one: `rename` is atomic), so a
dispatcher never sees a half-written bundle. The version is a content hash of the manifest and
the net files and the parameters, so deploying the same thing twice gives the same version.

A dispatcher accepts either such a target (it follows `current`), a bundle folder, or a plain
compiled nets folder / its manifest.json (`generated_nets/`), whose version is then the same
content hash.

A dispatcher outside development mode is given a `Trust`: the public keys it trusts and the
folder it may load from. It then loads only a bundle inside that folder whose `bundle.json`
carries a valid signature of a trusted key and whose manifest and parameters are the ones
`bundle.json` names by sha256 (the manifest names every net file by sha256, the loader checks
them): anything else is refused with the reason. Every file is read with a size limit and a
regular-file check (a FIFO never blocks the reader).

No ROS here: the node (`dispatcher.ros.node`) and the CLI (`rulelang deploy`) both use this module.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from cryptography.hazmat.primitives.asymmetric.ed25519 import Ed25519PrivateKey

from dispatcher.deploy.loader import Bundle, load_bundle
from dispatcher.deploy.signing import (
    MAX_SIGNATURE_FILE_BYTES,
    SIGNATURE_FILE,
    PublicKey,
    SigningError,
    key_id_of,
    read_small,
    sign_bundle,
    verify_bundle,
)
from dispatcher.engine.executive import ParamError, resolve_params
from rulecore.diagnostics import Diagnostic
from rulecore.errors import InputError
from rulecore.manifest import MANIFEST, MAX_MANIFEST_BYTES, Manifest, ManifestError, read_manifest

CURRENT = "current"
BUNDLES = "bundles"
BUNDLE_INFO = "bundle.json"
PARAMS = "params.yaml"
KEEP = 5  # bundles kept besides the current one (older ones are pruned)
MAX_PARAMS_BYTES = 256 * 1024
MAX_INFO_BYTES = 256 * 1024


class DeployError(InputError):
    """A bundle that cannot be written or read; the text says why."""


@dataclass(frozen=True, slots=True)
class Trust:
    """What a dispatcher trusts: bundles signed by one of `keys`, from inside `root`."""

    keys: dict[str, PublicKey]
    root: Path


@dataclass
class LoadedBundle:
    """A bundle read for a dispatcher: the nets that loaded, its version and parameters, and
    every problem (a dispatcher refuses a reload with any `errors`)."""

    directory: Path
    version: str
    bundle: Bundle
    params: dict[str, Any] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)
    signed_by: str = ""  # the key id of a verified signature ("" unverified: development)

    @property
    def errors(self) -> list[str]:
        return self.problems + [_diag_text(d) for d in self.bundle.errors]


def _diag_text(d: Diagnostic) -> str:
    # The location (file, net) is where a loader diagnostic names its file: not in the text.
    where = f"{d.location}: " if d.file or d.net or d.span else ""
    return f"{where}{d.message} [{d.code}]"


# --------------------------------------------------------------------------- reading


def bundle_dir(path: str | Path) -> Path:
    """The folder holding manifest.json for a target, a bundle, a nets folder or a manifest."""
    p = Path(path)
    try:
        if p.name == MANIFEST and p.is_file():
            return p.parent
        if (p / CURRENT).exists():
            return (p / CURRENT).resolve()
    except OSError:  # e.g. a component longer than the OS allows: the caller reports it
        pass
    return p


def read_params(path: Path) -> dict[str, Any]:
    """A parameter-overrides YAML file `{net: {param: value}}` (empty file: none)."""
    try:
        data = read_small(path, MAX_PARAMS_BYTES)
    except SigningError as exc:
        raise DeployError(f"parameters: {exc}") from None
    try:
        value = yaml.safe_load(data.decode("utf-8")) if data.strip() else {}
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise DeployError(f"parameters {str(path)!r} are not YAML: {exc}") from None
    if value is None:
        return {}
    if not isinstance(value, dict) or not all(isinstance(v, dict) for v in value.values()):
        raise DeployError(f"parameters {str(path)!r} must be a mapping {{net: {{param: value}}}}")
    return value


def load_for_dispatch(path: str | Path, params_file: str | Path | None = None,
                      params_given: dict[str, Any] | None = None,
                      trust: Trust | None = None) -> LoadedBundle:
    """Read and validate a whole bundle (never raises on bad content: see `.errors`).
    Parameters: `params_given`, else the file `params_file`, else the bundle's params.yaml.
    With `trust`, only a signed bundle inside `trust.root` loads (see the module text)."""
    directory = bundle_dir(path)
    info: dict[str, Any] = {}
    problems: list[str] = []
    signed_by = ""
    info_bytes = b""
    try:
        info_bytes = read_small(directory / BUNDLE_INFO, MAX_INFO_BYTES)
        info = json.loads(info_bytes.decode("utf-8"))
        if not isinstance(info, dict):
            info, problems = {}, [f"{BUNDLE_INFO} is not a JSON object"]
    except SigningError as exc:
        if _exists(directory / BUNDLE_INFO) or trust is not None:
            problems.append(f"{BUNDLE_INFO}: {exc}")
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        problems.append(f"{BUNDLE_INFO} is unreadable: {exc}")
    if trust is not None and not problems:
        try:
            signed_by = _verify(directory, info_bytes, info, trust)
        except (SigningError, DeployError) as exc:
            problems.append(f"not a trusted bundle: {exc}")
    if trust is not None and problems:
        # Nothing of an untrusted bundle is parsed.
        return LoadedBundle(directory, str(info.get("version", "unknown"))[:64],
                            Bundle(directory), {}, problems)
    bundle = load_bundle(directory)
    params: dict[str, Any] = {}
    chosen = Path(params_file) if params_file else directory / PARAMS
    if params_given is not None:
        params = params_given
    elif params_file or _exists(chosen):
        try:
            params = read_params(chosen)
        except DeployError as exc:
            problems.append(str(exc))
    # A deployed bundle names its version; a plain nets folder gets the same content hash.
    version = str(info.get("version") or bundle_version(directory, params))
    if bundle.programs and not bundle.errors:
        try:
            resolve_params(bundle.programs, params)
        except ParamError as exc:
            problems.append(f"parameters do not fit the nets: {exc}")
    if not bundle.programs and not bundle.errors:
        problems.append(f"{str(directory)!r} holds no nets")
    return LoadedBundle(directory, version, bundle, params, problems, signed_by)


def _exists(path: Path) -> bool:
    """Whether anything is at `path` (a name the OS refuses, e.g. too long, is nothing)."""
    try:
        return path.exists()
    except OSError:
        return False


def _verify(directory: Path, info_bytes: bytes, info: dict[str, Any], trust: Trust) -> str:
    """The key id that signed the bundle; raises when it is not a trusted bundle of the root."""
    try:
        real, root = directory.resolve(strict=True), trust.root.resolve(strict=True)
    except OSError as exc:
        raise DeployError(f"cannot resolve {str(directory)!r}: {exc.strerror or exc}") from None
    if not real.is_relative_to(root):
        raise DeployError(f"{str(real)!r} is outside {str(root)!r}, the folder this "
                          "dispatcher loads bundles from")
    sig = read_small(directory / SIGNATURE_FILE, MAX_SIGNATURE_FILE_BYTES)
    key_id = verify_bundle(info_bytes, sig, trust.keys)
    files = info.get("files")
    if not isinstance(files, dict) or MANIFEST not in files or PARAMS not in files:
        raise DeployError(f"{BUNDLE_INFO} does not name the hashes of {MANIFEST} and {PARAMS}")
    for name, limit in ((MANIFEST, MAX_MANIFEST_BYTES), (PARAMS, MAX_PARAMS_BYTES)):
        digest = hashlib.sha256(read_small(directory / name, limit)).hexdigest()
        if digest != files[name]:
            raise DeployError(f"{name} is not the file that was signed (sha256 {digest[:12]}, "
                              f"signed {str(files[name])[:12]})")
    return key_id


# --------------------------------------------------------------------------- writing


def bundle_version(directory: Path, params: dict[str, Any]) -> str:
    """A content hash: the manifest, every net file it lists (as they are, so a file changed
    after compiling is another version) and the parameters."""
    digest = hashlib.sha256()
    try:
        manifest = read_manifest(directory)
    except ManifestError:
        return "unknown"
    digest.update(manifest.data)
    for name in manifest.files:
        if "/" not in name and not name.startswith("."):
            try:
                digest.update(name.encode() + b"\0" + (directory / name).read_bytes())
            except OSError:
                digest.update(name.encode() + b"\0<missing>")
    digest.update(json.dumps(params, sort_keys=True, default=str).encode())
    return digest.hexdigest()[:12]


@dataclass(frozen=True, slots=True)
class Deployed:
    version: str
    directory: Path  # bundles/<version>
    previous: str | None  # the version `current` pointed to before, if any
    unchanged: bool  # the same bundle was already current


def deploy(nets_dir: str | Path, target: str | Path,
           params_file: str | Path | None = None, check: bool = True,
           key: Ed25519PrivateKey | None = None) -> Deployed:
    """Write the nets (and parameter overrides) as the target's new current bundle, signed
    with `key` (an unsigned bundle loads only in a dispatcher's development mode).

    With `check`, the whole bundle is validated first (every net loads, the parameters fit)
    and a broken one raises `DeployError` before anything is written."""
    src = bundle_dir(nets_dir)
    if not (src / MANIFEST).is_file():
        raise DeployError(f"{str(nets_dir)!r} is not a compiled nets folder (no {MANIFEST}); "
                          "run `rulelang compile RULES -o DIR` first")
    params = read_params(Path(params_file)) if params_file else {}
    if check:
        loaded = load_for_dispatch(src, params_file)
        if loaded.errors:
            raise DeployError("the bundle is refused:\n  " + "\n  ".join(loaded.errors))
    try:
        manifest = read_manifest(src)
    except ManifestError as exc:
        raise DeployError(f"{str(nets_dir)!r}: {exc}") from None
    version = bundle_version(src, params)
    if key is not None:  # a signed bundle is another bundle than the unsigned one
        version = hashlib.sha256(f"{version}:{key_id_of(key.public_key())}".encode()
                                 ).hexdigest()[:12]
    root = Path(target)
    bundles = root / BUNDLES
    bundles.mkdir(parents=True, exist_ok=True)
    previous = _current_version(root)
    final = bundles / version
    if not final.is_dir():
        _write_bundle_dir(src, manifest, params, version, bundles, final, key)
    if previous == version:
        return Deployed(version, final, previous, True)
    _point_current(root, version)
    _prune(bundles, keep={version, previous or ""})
    return Deployed(version, final, previous, False)


def _write_bundle_dir(src: Path, manifest: Manifest, params: dict[str, Any],
                      version: str, bundles: Path, final: Path,
                      key: Ed25519PrivateKey | None) -> None:
    tmp = Path(tempfile.mkdtemp(prefix=".tmp-", dir=bundles))
    try:
        files = [MANIFEST, *manifest.files]
        hashes: dict[str, str] = {}
        for name in files:
            if "/" in name or name.startswith("."):
                raise DeployError(f"the manifest names {name!r}, which is not a plain file name")
            data = (src / name).read_bytes()
            hashes[name] = hashlib.sha256(data).hexdigest()
            _write_synced(tmp / name, data)
        params_bytes = yaml.safe_dump(params, sort_keys=True).encode()
        hashes[PARAMS] = hashlib.sha256(params_bytes).hexdigest()
        _write_synced(tmp / PARAMS, params_bytes)
        info = {"format": 1, "version": version,
                "compiler": manifest.content.get("compiler", ""),
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "source": str(src.resolve()),
                "files": hashes, "start": manifest.start}
        info_bytes = json.dumps(info, indent=2).encode()
        _write_synced(tmp / BUNDLE_INFO, info_bytes)
        if key is not None:
            _write_synced(tmp / SIGNATURE_FILE, sign_bundle(info_bytes, key))
        _fsync_dir(tmp)
        os.rename(tmp, final)
        _fsync_dir(final.parent)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise DeployError(f"cannot write the bundle: {exc.strerror or exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _write_synced(path: Path, data: bytes) -> None:
    with open(path, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _current_version(root: Path) -> str | None:
    link = root / CURRENT
    if not link.is_symlink():
        return None
    return Path(os.readlink(link)).name


def _point_current(root: Path, version: str) -> None:
    # A relative link, so the target folder can be moved or mounted elsewhere.
    tmp = root / f".{CURRENT}.tmp-{os.getpid()}"
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    os.symlink(Path(BUNDLES) / version, tmp)
    os.replace(tmp, root / CURRENT)
    _fsync_dir(root)


def _prune(bundles: Path, keep: set[str]) -> None:
    """Old bundles beyond the newest KEEP go (a running dispatcher holds its nets in memory)."""
    dirs = sorted((d for d in bundles.iterdir() if d.is_dir() and not d.name.startswith(".")),
                  key=lambda d: d.stat().st_mtime, reverse=True)
    for d in dirs[KEEP:]:
        if d.name not in keep:
            shutil.rmtree(d, ignore_errors=True)
