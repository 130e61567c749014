"""Rewrite a run folder's .pvd files to list only the frames whose files are present.

    python lab/subset_series.py RUN_DIR [RUN_DIR ...]      # with turbsph importable (installed, or PYTHONPATH=.)

For run folders copied back from a GPU machine with a subset of their frames
(the device tool returns at most 64 MiB): the figure commands and ParaView
then open the subset as a series. The original .pvd is kept as .pvd.full.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from turbsph.vtk_io.series import read_pvd, write_pvd


def subset(run_dir: Path) -> list[tuple[str, int, int]]:
    done = []
    for pvd in sorted(run_dir.glob("*.pvd")):
        entries = read_pvd(pvd)
        kept = [e for e in entries if (pvd.parent / e.file).exists()]
        if len(kept) != len(entries):
            full = pvd.with_suffix(".pvd.full")
            if not full.exists():
                shutil.copy2(pvd, full)
            write_pvd(pvd, kept)
        done.append((pvd.name, len(kept), len(entries)))
    return done


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    for d in args:
        for name, kept, total in subset(Path(d)):
            print(f"{d}/{name}: {kept} of {total} frames present")
    return 0


if __name__ == "__main__":
    sys.exit(main())
