"""Print the README's scenario tables from an evaluation run folder (results.json + results.md):
Table 1, free space and hazards by region, per-scenario F1 with blind-spot hazard recall, and the
depth table for scenarios 1 and 6.

    python scripts/readme_tables.py outputs/eval/<time>
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

REGION_METHODS = [
    "lidar", "image", "fusion:conservative", "fusion:uncertainty", "fusion:conservative[head:grey]",
    "fusion:uncertainty[head:grey]", "head:grey", "head:grey+depth+logvar", "depth:gp", "depth:gp-uncertain",
    "depth:guided",
]  # fmt: skip
SCENARIO_METHODS = ["lidar", "image", "fusion:conservative", "fusion:uncertainty", "fusion:uncertainty[head:grey]"]


def _section(md: str, heading: str) -> list[str]:
    lines = md.splitlines()
    i = lines.index(heading)
    out = []
    for line in lines[i + 1 :]:
        if line.startswith("#"):
            break
        out.append(line)
    return [x for x in out if x.startswith("|")]


def main(run: str) -> None:
    run_dir = Path(run)
    rows = json.loads((run_dir / "results.json").read_text())
    md = (run_dir / "results.md").read_text()
    at = {(r["scenario"], r["method"], r.get("region", "image")): r for r in rows}
    print("#### Table 1: free space from fused depth (all scenarios pooled)\n")
    print("\n".join(_section(md, "## Table 1: free space from fused depth (all scenarios pooled)")))
    print("\n#### Free space and hazards by region (all scenarios pooled)\n")
    print("F1 / accuracy / hazard recall (visible hazard instances, summed over the scored frames, in brackets).\n")
    print("| method | whole image | blind spot | LiDAR band (<= 20 m) |\n|---|---|---|---|")
    for m in REGION_METHODS:
        cells = []
        for region in ("image", "blind_spot", "lidar_band"):
            r = at.get(("all", m, region))
            cells.append("" if r is None else f"{r['f1']:.3f} / {r['accuracy']:.3f} / {r['hazard_recall']:.3f} "
                         f"({r['hazards']})")  # fmt: skip
        print(f"| {m} | " + " | ".join(cells) + " |")
    print("\n#### Per scenario: F1 over the whole image, and blind-spot hazard recall\n")
    print("| scenario | " + " | ".join(SCENARIO_METHODS) + " | best of lidar / image / conservative / uncertainty |")
    print("|---" * (len(SCENARIO_METHODS) + 2) + "|")
    for s in sorted({r["scenario"] for r in rows if r["scenario"] != "all"}):
        cells, best = [], None
        for m in SCENARIO_METHODS:
            r, b = at.get((s, m, "image")), at.get((s, m, "blind_spot"))
            cells.append("" if r is None else f"{r['f1']:.3f} ({b['hazard_recall']:.3f})")
            if r is not None and m in SCENARIO_METHODS[:4] and (best is None or r["f1"] > best[1]):
                best = (m.replace("fusion:", ""), r["f1"])
        print(f"| {s} | " + " | ".join(cells) + f" | {best[0] if best else ''} |")
    head = next(line for line in md.splitlines() if line.startswith("## Depth and uncertainty"))
    depth = _section(md, head)
    print("\n#" + "#" * 3 + head[2:] + "\n")
    print("\n".join(depth[:2] + [x for x in depth[2:] if x.startswith(("| scenario1 ", "| scenario6 "))]))


if __name__ == "__main__":
    main(sys.argv[1])
