"""`rulelang keys`: make an Ed25519 key pair for signing bundles and requests, and show a key's id."""

from __future__ import annotations

import argparse
from pathlib import Path

from rulelang.cli import errors


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("keys", help="make signing keys (Ed25519), show key ids",
                       description="Signing keys for `rulelang deploy --key` (bundles) and for "
                                   "control requests (run, kill, reload). The dispatcher trusts "
                                   "the public halves it is given (trusted_keys:=, policy:=); "
                                   "docs/security.md explains the model. The same files come "
                                   "from `openssl genpkey -algorithm ed25519 -out NAME.key` and "
                                   "`openssl pkey -in NAME.key -pubout -out NAME.pub`.")
    ks = p.add_subparsers(dest="keys_command", metavar="ACTION")
    gen = ks.add_parser("generate", help="write NAME.key (private, mode 0600) and NAME.pub")
    gen.add_argument("name", help="the key's name (file stem)")
    gen.add_argument("-o", "--out", type=Path, default=Path("."), help="folder  [.]")
    gen.set_defaults(func=run_generate)
    show = ks.add_parser("id", help="print the key id of a key file (public or private)")
    show.add_argument("file", type=Path)
    show.set_defaults(func=run_id)
    def usage(args: argparse.Namespace) -> int:
        p.print_help()
        return 2

    p.set_defaults(func=usage)


def run_generate(args: argparse.Namespace) -> int:
    from dispatcher.deploy.signing import generate

    name = str(args.name)
    if not name or "/" in name or name.startswith("."):
        return errors.fail(args, f"{name!r} is not a plain file name")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        key = generate(args.out / f"{name}.key", args.out / f"{name}.pub")
    except OSError as exc:
        return errors.fail(args, str(exc))
    print(f"key {key.key_id}: private {args.out / (name + '.key')} (keep it secret), "
          f"public {args.out / (name + '.pub')}")
    return 0


def run_id(args: argparse.Namespace) -> int:
    from dispatcher.deploy.signing import load_public

    print(load_public(args.file).key_id)
    return 0
