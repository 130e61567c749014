"""The 2D dam break's surge front against Koshizuka & Oka (1996) and Martin & Moyce (1952), per override set (CPU).

    python lab/surge_front.py OUT.json [--variant NAME KEY=VALUE ...] ...

Each ``--variant`` runs ``pipelines.validation.run_surge_front`` (sample_scenes/dam_break_2d_ko.toml, T <= 2.8) with
its overrides; ``--variant default`` alone runs the defaults. Prints and writes every metric with the commit.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path

from turbsph.pipelines import validation as v

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out")
    ap.add_argument("--variant", nargs="+", action="append", metavar=("NAME", "KEY=VALUE"), required=True)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=REPO).stdout.strip()
    rows = []
    for name, *overrides in args.variant:
        r = v.run_surge_front(overrides)
        row = {"variant": name, "overrides": overrides, **{k: x for k, x in r.items() if k not in ("T", "Z")}, "T": list(r["T"]), "Z": list(r["Z"])}
        rows.append(row)
        print(name, {k: (round(x, 4) if isinstance(x, float) else x) for k, x in row.items() if k not in ("T", "Z", "overrides")}, flush=True)
    record = {"commit": commit, "machine": platform.processor() or platform.machine(), "date": time.strftime("%Y-%m-%d"), "rows": rows}
    Path(args.out).write_text(json.dumps(record, indent=1, default=float) + "\n")
    print("wrote", args.out)


if __name__ == "__main__":
    main()
