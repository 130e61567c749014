"""Two ``turbsph bench speed`` results side by side: ms per step of each (variant, loop, size), and new / old.

    python lab/compare_speed.py OLD.json NEW.json

Reads the rows of either JSON format (older trees wrote a bare list of rows; now ``{"rows": [...], "hardware": ...}``).
"""

from __future__ import annotations

import json
import sys


def rows_of(path: str) -> dict:
    data = json.load(open(path))
    rows = data["rows"] if isinstance(data, dict) else data
    return {(r["variant"], "graph" if r.get("graph") else "host", r["target"]): r for r in rows if "ms_per_step" in r}


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    old, new = (rows_of(p) for p in argv)
    print("| variant | loop | target particles | old ms/step | new ms/step | new / old |")
    print("|---|---|---:|---:|---:|---:|")
    for key in sorted(set(old) | set(new), key=lambda k: (k[2], k[0], k[1])):
        a, b = old.get(key), new.get(key)
        ratio = f"{b['ms_per_step'] / a['ms_per_step']:.3f}" if a and b else "-"
        print(f"| {key[0]} | {key[1]} | {key[2]:,} | {a['ms_per_step']:.3f} | " if a else f"| {key[0]} | {key[1]} | {key[2]:,} | - | ", end="")
        print(f"{b['ms_per_step']:.3f} | {ratio} |" if b else f"- | {ratio} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
