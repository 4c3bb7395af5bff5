"""``gcs keygen FILE``: a new MAVLink signing key (32 random bytes, 64 hex digits), readable
by its owner only. The mission names it (``[security] signing_key_file``); gcs run hands it
to the vehicle-sim processes it starts through their environment, and derives the gamma
messages' key from it (gcs.network.payload.gamma_key)."""

from __future__ import annotations

import argparse
import os
import secrets
import sys

from gcs.commands.common import EXIT_INVALID

KEY_BYTES = 32


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    k = sub.add_parser("keygen", help="write a new MAVLink signing key file (mode 0600)")
    k.add_argument("file")
    k.add_argument("--force", action="store_true", help="replace a file that exists")
    k.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if args.force else os.O_EXCL)
    try:
        fd = os.open(args.file, flags, 0o600)
    except FileExistsError:
        print(f"gcs keygen: {args.file}: exists (--force replaces it)", file=sys.stderr)
        return EXIT_INVALID
    except OSError as exc:
        print(f"gcs keygen: {args.file}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INVALID
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(secrets.token_hex(KEY_BYTES) + "\n")
    os.chmod(args.file, 0o600)  # an existing file replaced keeps no wider mode
    print(
        f"gcs keygen: wrote {args.file}; name it in the mission: "
        f'[security] signing_key_file = "{args.file}"'
    )
    return 0
