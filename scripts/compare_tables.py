"""Compare the numbers of the markdown tables of two documents (e.g. docs/scenarios.md against the
tables a new run generates, or an older README's tables against docs/): each cell is keyed by its
table's heading, the row's label (its first cells up to the first number) and the column's header;
prints how many common cells agree and every one that differs; writes nothing.

    python scripts/compare_tables.py docs/scenarios.md /tmp/scenarios_new.md [--ignore "ms/frame"]

Exit status 1 when a common cell differs (0 when all agree).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

NUMBER = re.compile(r"^-?\d+(\.\d+)?(e-?\d+)?$")


def cells(path: Path, ignore: set[str]) -> dict[tuple[str, str, str], str]:
    """``(heading, row label, column) -> cell text`` of every table row whose cell holds a number."""
    out: dict[tuple[str, str, str], str] = {}
    heading, header = "", None
    for line in path.read_text().splitlines():
        if line.startswith("#"):
            heading, header = line.lstrip("#").strip(), None
            continue
        if not line.startswith("|"):
            header = None
            continue
        row = [c.strip() for c in line.strip().strip("|").split("|")]
        if header is None:
            header = row
            continue
        if all(set(c) <= set("-: ") for c in row):
            continue
        first_num = next((i for i, c in enumerate(row) if NUMBER.match(c.split(" ")[0] or "x")), len(row))
        label = " / ".join(row[: max(first_num, 1)])
        for col, c in zip(header, row, strict=False):
            if col in ignore or not c:
                continue
            out[(heading, label, col)] = c
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("old", type=Path)
    ap.add_argument("new", type=Path)
    ap.add_argument("--ignore", action="append", default=["ms/frame", "ms"], help="a column header to skip")
    a = ap.parse_args()
    for path in (a.old, a.new):
        if not path.is_file():
            ap.error(f"{path}: no such file")
    old, new = cells(a.old, set(a.ignore)), cells(a.new, set(a.ignore))
    common = [k for k in old if k in new]
    differ = [k for k in common if old[k] != new[k]]
    print(f"cells: old {len(old)}, new {len(new)}, common {len(common)}, equal {len(common) - len(differ)}")
    for k in differ:
        print(f"  {k[0]} | {k[1]} | {k[2]}: {old[k]} -> {new[k]}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
