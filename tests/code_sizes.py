"""How big the code's modules and functions are: ``python -m tests.code_sizes [PATH ...]``.

Prints every module over MODULE_LINES lines and every function or method over FUNCTION_LINES
(lines from its ``def`` to its last line, docstring included), largest first, then the longest
function of all. The counts are physical lines (``wc -l`` for modules), so anyone can check
them by hand.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
MODULE_LINES = 400
FUNCTION_LINES = 50


@dataclass(frozen=True)
class Size:
    where: str
    lines: int


def module_sizes(paths: list[Path]) -> list[Size]:
    out = []
    for p in paths:
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            out.append(Size(str(f.relative_to(ROOT)), len(f.read_text().splitlines())))
    return sorted(out, key=lambda s: -s.lines)


def function_sizes(paths: list[Path]) -> list[Size]:
    out = []
    for p in paths:
        for f in sorted(p.rglob("*.py")) if p.is_dir() else [p]:
            tree = ast.parse(f.read_text())
            owner: dict[int, str] = {
                id(item): node.name
                for node in ast.walk(tree)
                if isinstance(node, ast.ClassDef)
                for item in node.body
            }
            for node in ast.walk(tree):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    cls = owner.get(id(node))
                    name = f"{cls}.{node.name}" if cls else node.name
                    n = (node.end_lineno or node.lineno) - node.lineno + 1
                    out.append(Size(f"{f.relative_to(ROOT)}:{node.lineno} {name}", n))
    return sorted(out, key=lambda s: -s.lines)


def main(argv: list[str]) -> int:
    paths = [ROOT / a for a in argv] or [ROOT / "gcs", ROOT / "vehicle_sim"]
    mods, funcs = module_sizes(paths), function_sizes(paths)
    print(f"modules over {MODULE_LINES} lines:")
    for s in mods:
        if s.lines > MODULE_LINES:
            print(f"  {s.lines:5d}  {s.where}")
    print(f"functions over {FUNCTION_LINES} lines:")
    for s in funcs:
        if s.lines > FUNCTION_LINES:
            print(f"  {s.lines:5d}  {s.where}")
    print(
        f"{len(mods)} modules, {sum(m.lines for m in mods)} lines; longest function: "
        f"{funcs[0].where} ({funcs[0].lines} lines)"
        if funcs
        else "no functions"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
