"""What ``turbsph run`` tells the user on stderr: progress, the disk estimate, the summary, the stop line."""

from __future__ import annotations

import os
import shutil
import sys
import time
from pathlib import Path
from typing import Optional, Sequence


class Progress:
    """Frame, simulated time, particles, steps/s, particle-steps/s and ETA on stderr."""

    def __init__(self, total_frames: int, quiet: bool, first_frame: int = 0):
        self.total = total_frames
        self.first = first_frame  # frames before it were done by an earlier (resumed) run
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.t_start = time.perf_counter()
        self.open_line = False  # a tty progress line without its newline yet

    def update(self, frame: int, sim_time: float, particles: int, steps: int, seconds: float) -> None:
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.t_start
        rate = steps / seconds if seconds > 0 else 0.0
        eta = elapsed / max(frame - self.first, 1) * (self.total - frame)
        line = (
            f"frame {frame}/{self.total}  t={sim_time:.4f} s  {particles:,} particles  "
            f"{rate_text(rate)} steps/s  {rate * particles:.3g} particle-steps/s  ETA {hms(eta)}"
        )
        if self.tty:
            self.open_line = frame < self.total
            print("\r" + line + "   ", end="" if self.open_line else "\n", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def end_line(self) -> None:
        """End a pending tty progress line, so that a message after it starts a line of its own."""
        if self.open_line:
            print(file=sys.stderr, flush=True)
            self.open_line = False


def hms(seconds: float) -> str:
    """Seconds as H:MM:SS."""
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def rate_text(per_second: float) -> str:
    """A rate with useful precision: 1,459 / 63.4 / 4.12 / 0.231."""
    if per_second >= 100:
        return f"{per_second:,.0f}"
    if per_second >= 10:
        return f"{per_second:.1f}"
    if per_second >= 1:
        return f"{per_second:.2f}"
    return f"{per_second:.3g}"


def bytes_text(size: float) -> str:
    """1.2 GB, 340 MB, 12 kB (decimal units, as ``df -H``)."""
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{int(size)} B"


def folder_bytes(folder: Path) -> int:
    """Bytes of the files directly in ``folder`` (a run folder has no subfolders)."""
    total = 0
    with os.scandir(folder) as entries:
        for entry in entries:
            try:
                if entry.is_file(follow_symlinks=False):
                    total += entry.stat(follow_symlinks=False).st_size
            except OSError:
                pass
    return total


class RunTotals:
    """Steps, step wall time and particle-steps summed over the frames this process ran."""

    def __init__(self):
        self.frames = 0
        self.steps = 0
        self.step_seconds = 0.0
        self.particle_steps = 0

    def add(self, steps: int, seconds: float, particles: int) -> None:
        self.frames += 1
        self.steps += steps
        self.step_seconds += seconds
        self.particle_steps += steps * particles


def print_disk_estimate(out: Path, writers: Sequence, index: int, frames: int) -> None:
    """After frame ``index`` (the first this process simulated): its size times the frames left, against the free space."""
    from turbsph.vtk_io.series import frame_file_name

    for writer in writers:
        writer.flush()
    try:
        per_frame = sum((out / frame_file_name(w.series_name, index)).stat().st_size for w in writers)
        need = folder_bytes(out) + per_frame * (frames - index)
        free = shutil.disk_usage(out).free
    except OSError:
        return
    more = per_frame * (frames - index)
    line = (f"turbsph: frame {index} is {bytes_text(per_frame)}; the run will take about {bytes_text(need)} in {out} "
            f"({bytes_text(free)} free)")
    if more > free:
        line = (f"turbsph: warning: the {frames - index} frames left need about {bytes_text(more)} but the disk of {out} has "
                f"{bytes_text(free)} free; the run will stop (exit 4) when it is full")
    print(line, file=sys.stderr, flush=True)


def print_summary(out: Path, scene, progress, totals: RunTotals, last_good: int, first: int, preview: Optional[Path],
                  wall_net: int = 0) -> None:
    """Wall time, frames, steps, particle-steps/s, disk used, the wall net's count where it stopped any, the output and
    how to open it (stderr)."""
    progress.end_line()
    wall = time.perf_counter() - progress.t_start
    rate = totals.particle_steps / totals.step_seconds if totals.step_seconds > 0 else 0.0
    steps_rate = totals.steps / totals.step_seconds if totals.step_seconds > 0 else 0.0
    done = f"frames {first + 1}..{last_good}" if first else f"{last_good} frames"
    pvd = out / f"{scene.name}.pvd"
    print(
        f"turbsph: done: {done} ({last_good / scene.output.frame_rate:.4g} s simulated) in {hms(wall)}, {totals.steps:,} steps "
        f"({rate_text(steps_rate)} steps/s, {rate:.3g} particle-steps/s), {bytes_text(folder_bytes(out))} in {out}",
        file=sys.stderr,
    )
    if wall_net:
        print(f"turbsph: the wall net stopped {wall_net:,} particle-steps at a wall's first layer (each frame's count: field "
              "data wall_net)", file=sys.stderr)
    print(f"turbsph: open it in ParaView: paraview {pvd}", file=sys.stderr)
    if preview is not None:
        print(f"turbsph: preview of frame {last_good}: {preview}", file=sys.stderr)


def kept_frames(last_good: int, out) -> str:
    """What an interrupted run leaves on disk, for its one-line error."""
    return f"frames 0..{last_good} are kept in {out}" if last_good >= 0 else f"no frame was written to {out}"


def stopped_line(signal_name: str, last_good: int, frames: int, out: Path, checkpoint_frame: Optional[int]) -> str:
    """The one line a run stopped by a signal ends with: what is kept, and the command that continues it."""
    kept = f"frames 0..{last_good} of {frames} are kept in {out}" if last_good >= 0 else f"no frame was written to {out}"
    if checkpoint_frame is None:
        return f"turbsph: stopped by {signal_name}: {kept}; it wrote no checkpoint (--checkpoint-every 0), so it cannot be resumed"
    after = "" if checkpoint_frame == last_good else f" from its checkpoint after frame {checkpoint_frame}"
    return f"turbsph: stopped by {signal_name}: {kept}; 'turbsph run --resume {out}' continues it{after}"
