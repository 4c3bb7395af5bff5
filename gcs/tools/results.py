"""``gcs results FILE``: the measured tables of a Markdown file, made again by their commands.

A table that a command made stands in the file between two comments that name the command::

    <!-- results: gcs variants configs/square_swap_held.toml -->
    *Made by `gcs variants configs/square_swap_held.toml`.*

    | variant | status | ... |
    |---|---|---|
    <!-- /results -->

``gcs results docs/results.md`` runs each block's command (``python -m gcs ...`` from the
folder it is run in, one after another) and puts in place of the block's content a line that
names the command and what the command printed: its table (the lines that begin with ``|``)
or, when it printed none, its output in a code block. The text around the blocks, which says
what the figures mean, is left as it is: read it again after the tables moved.
``--list`` prints the commands, ``--only TEXT`` runs the blocks whose command contains TEXT.
A command that fails leaves its block as it was and is named; the exit code is then 1.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Block", "find_blocks", "render", "regenerate"]

_OPEN = re.compile(r"^<!-- results: (gcs .+?) -->$")
_CLOSE = "<!-- /results -->"


@dataclass(frozen=True)
class Block:
    command: str
    """The command as written after ``results:``, beginning with ``gcs``."""
    start: int
    """Index of the opening comment's line."""
    end: int
    """Index of the closing comment's line."""


class ResultsError(ValueError):
    """The file's blocks are not well formed (said with the file and line)."""


def find_blocks(path: Path, lines: list[str]) -> list[Block]:
    blocks = []
    open_at: tuple[str, int] | None = None
    for k, line in enumerate(lines):
        m = _OPEN.match(line.strip())
        if m:
            if open_at is not None:
                raise ResultsError(f"{path}:{k + 1}: a results block opens inside another")
            open_at = (m.group(1), k)
        elif line.strip() == _CLOSE:
            if open_at is None:
                raise ResultsError(f"{path}:{k + 1}: {_CLOSE} closes no block")
            blocks.append(Block(open_at[0], open_at[1], k))
            open_at = None
    if open_at is not None:
        raise ResultsError(f"{path}:{open_at[1] + 1}: the block of {open_at[0]!r} is not closed")
    return blocks


def render(command: str, output: str) -> list[str]:
    """A block's content for what its command printed: its tables (one blank line between two
    of them), or all of it as a code block when it printed none."""
    table: list[str] = []
    gap = False
    for ln in output.splitlines():
        if ln.startswith("|"):
            if gap and table:
                table.append("")
            table.append(ln)
            gap = False
        else:
            gap = True
    body = table if table else ["```", *output.rstrip("\n").splitlines(), "```"]
    return [f"*Made by `{command}`.*", "", *body]


def run_command(command: str) -> tuple[int, str, str]:
    """``gcs ARGS`` as ``python -m gcs ARGS``: exit code, stdout, stderr."""
    args = command.split()[1:]
    r = subprocess.run([sys.executable, "-m", "gcs", *args], capture_output=True, text=True)
    return r.returncode, r.stdout, r.stderr


def regenerate(
    path: Path,
    only: str | None = None,
    run: Callable[[str], tuple[int, str, str]] = run_command,
    say: Callable[[str], None] = print,
) -> int:
    """Make the file's blocks again; the number of commands that failed."""
    lines = path.read_text(encoding="utf-8").splitlines()
    blocks = find_blocks(path, lines)
    failed = 0
    # from the last block to the first, so that the earlier blocks' line numbers hold
    for b in reversed([b for b in blocks if only is None or only in b.command]):
        t0 = time.monotonic()
        code, out, err = run(b.command)
        # exit code 1 is a flight that completed degraded, which a table may well show
        if code not in (0, 1) or not out.strip():
            failed += 1
            last = (err.strip().splitlines() or ["no output"])[-1]
            say(f"failed ({code}): {b.command}: {last}")
            continue
        lines[b.start + 1 : b.end] = render(b.command, out)
        say(f"made again in {time.monotonic() - t0:.0f} s: {b.command}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return failed
