"""The ``turbsph figure`` and ``turbsph analyze`` verbs.

    turbsph figure NAME RUN_DIR [RUN_DIR_B ...] [--out FILE] [--frames 0,1,2,3] [--pdf] [--panel-size WxH] [--cmap NAME]
    turbsph analyze RUN_DIR [RUN_DIR ...] [--out DIR] [--frames ...] [--bins N]

``turbsph.pipelines.cli``'s command table registers them with :func:`add_figure_command`
and :func:`add_analyze_command` and hands a parsed ``figure`` / ``analyze``
command to :func:`run_figure_command`; errors are :class:`turbsph.pipelines.errors.CliError`
(this module does not import ``turbsph.pipelines.cli``). Nothing
heavy (numpy, VTK, matplotlib) is imported until a verb runs, and nothing here
writes into a run folder: outputs go where ``--out`` says, by default into the
current folder.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from turbsph.pipelines.errors import EXIT_BAD_INPUT, EXIT_OUTPUT, CliError

FIGURES = {
    # name: (run folders it takes, what it shows)
    "figure3": ("CONVENTIONAL METHOD", "particles coloured by speed, two runs side by side (paper frames 455, 622)"),
    "figure4": ("RUN", "SPH particles and the instant kernels (<name>_kernels.pvd; paper frames 77, 103)"),
    "figure5": ("RUN", "vorticity magnitude per scale from below, 3 x 4 grid (paper frames 87, 117, 147, 177)"),
    "figure7": ("CONVENTIONAL METHOD", "water surface, two runs, frames 50, 100, 150 and 150 magnified"),
    "figure8": ("CONVENTIONAL METHOD", "water surface with obstacles, two runs, three camera angles (frames 50, 100, 150)"),
    "table1": ("CONV METHOD [CONV METHOD ...]", "time per frame, conventional vs method, with the paper's numbers (.md + .csv)"),
}
RUN_COUNTS = {"figure3": 2, "figure4": 1, "figure5": 1, "figure7": 2, "figure8": 2}


def _cli_error(message: str, code: int = EXIT_BAD_INPUT) -> CliError:
    """A :class:`turbsph.pipelines.errors.CliError` (exit 2, bad input, unless ``code`` says otherwise)."""
    return CliError(message, code)


def frame_list(text: str) -> list[int]:
    """``"0,1,2,3"`` -> [0, 1, 2, 3] (argparse type; negative numbers count from the last frame)."""
    try:
        frames = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected frame numbers separated by commas, e.g. 0,1,2,3; got {text!r}") from None
    if not frames:
        raise argparse.ArgumentTypeError("expected at least one frame number")
    return frames


def panel_size(text: str) -> tuple[int, int]:
    """``"360x240"`` -> (360, 240) (argparse type)."""
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT in pixels, e.g. 360x240; got {text!r}") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise argparse.ArgumentTypeError(f"panel size must be 16..4096 pixels per side, got {text!r}")
    return width, height


def add_figure_commands(subparsers) -> None:
    """Register ``figure`` and ``analyze`` on an argparse subparsers object (``ArgumentParser.add_subparsers()``)."""
    add_figure_command(subparsers)
    add_analyze_command(subparsers)


def add_figure_command(subparsers) -> None:
    """Register ``figure`` on an argparse subparsers object."""
    listing = "\n".join(f"  {name:8s} {runs}: {what}" for name, (runs, what) in FIGURES.items())
    figure = subparsers.add_parser(
        "figure", help="make one of the paper's figures (or Table 1) from run folders",
        description=f"Render a figure of the paper from run folders (headless).\n\n{listing}\n\n"
                    "Without --frames a figure shows the paper's frames; where a run ends before the paper's last one, "
                    "they are scaled to the run's last frame\n(e.g. figure5 on the 150-frame dam break: frames 74, 99, 125, 150), "
                    "and the frames used are printed on stderr.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    figure.add_argument("name", choices=list(FIGURES), help="which figure")
    figure.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders written by 'turbsph run'")
    figure.add_argument("--out", help="output file: .png or .pdf (table1: .md, with the .csv beside it); default NAME.png (table1.md) here")
    figure.add_argument("--frames", type=frame_list, help="frame numbers to show instead of the paper's (scaled to the run's length), e.g. 0,1,2,3 (--frames=-1: the last)")
    figure.add_argument("--pdf", action="store_true", help="also write a PDF beside the PNG (for print)")
    figure.add_argument("--panel-size", type=panel_size, metavar="WxH", help="pixels per panel, e.g. 360x240")
    figure.add_argument("--cmap", help="matplotlib colour map for figure3/4/5 (default jet: blue low, red high, as the paper)")


def add_analyze_command(subparsers) -> None:
    """Register ``analyze`` on an argparse subparsers object."""
    analyze = subparsers.add_parser(
        "analyze", help="kinetic energy, enstrophy per scale, vorticity histograms (CSV + PNG)",
        description="Kinetic energy, enstrophy per vorticity scale and vorticity-magnitude histograms over time "
                    "of one or more runs (their curves overlaid), as CSV and PNG.",
    )
    analyze.add_argument("runs", nargs="+", metavar="RUN_DIR", help="run folders written by 'turbsph run'")
    analyze.add_argument("--out", metavar="DIR", help="output folder (default: <first run's name>_analysis here)")
    analyze.add_argument("--frames", type=frame_list, help="frames to analyse (default every frame)")
    analyze.add_argument("--bins", type=int, default=40, help="histogram bins (default 40)")


def run_figure_command(args) -> int:
    """Run a parsed ``figure`` or ``analyze`` command; print the files written (one per line); return 0.

    Raises
    ------
    pipelines.errors.CliError
        Bad input (exit 2: missing run folder, frame or field) or unwritable output (exit 4).
    """
    from .analysis import PipelineError

    for run in args.runs:
        if not Path(run).is_dir():
            raise _cli_error(f"{run}: no such run folder")
    try:
        if args.command == "analyze":
            written = _analyze(args)
        elif args.name == "table1":
            written = _table1(args)
        else:
            written = _figure(args)
    except PipelineError as err:
        raise _cli_error(str(err)) from None
    except OSError as err:
        raise _cli_error(f"cannot write {err.filename or 'the output'}: {err.strerror or err}", EXIT_OUTPUT) from None
    for path in written:
        print(path)
    sys.stdout.flush()
    return 0


def _analyze(args) -> list[Path]:
    from .analysis import analyze_runs

    if args.bins < 1:
        raise _cli_error(f"--bins must be >= 1, got {args.bins}")
    out = Path(args.out) if args.out else Path(f"{Path(args.runs[0]).resolve().name}_analysis")
    return analyze_runs(args.runs, out, frames=args.frames, bins=args.bins)


def _table1(args) -> list[Path]:
    from .table1 import table1_rows, write_table1

    out = Path(args.out) if args.out else Path("table1.md")
    rows = table1_rows(args.runs)
    out.parent.mkdir(parents=True, exist_ok=True)
    return write_table1(rows, out)


def build_figure(args):
    """The :class:`turbsph.pipelines.figure_layout.FigureResult` a parsed ``figure`` command asks for (nothing written)."""
    from . import analysis, figures, surface_figures

    name = args.name
    if len(args.runs) != RUN_COUNTS[name]:
        raise _cli_error(f"figure {name} takes {RUN_COUNTS[name]} run folder(s) ({FIGURES[name][0]}), got {len(args.runs)}")
    if args.cmap is not None:
        import matplotlib

        if args.cmap not in matplotlib.colormaps:
            raise _cli_error(f"--cmap: unknown colour map {args.cmap!r} (e.g. jet, turbo, coolwarm)")
    if len(args.runs) == 2 and _same_folder(*args.runs):
        raise _cli_error(f"figure {name}: {args.runs[0]} and {args.runs[1]} are the same run folder; "
                         f"pass the conventional run first and the method's run second")
    records = [analysis.run_record(run, missing_ok=True) for run in args.runs]  # none yet while a run is in progress
    series = [analysis.read_run(run) for run in args.runs]
    domain = next((box for box in map(analysis.domain_bounds, records) if box is not None), None)
    labels = [analysis.run_label(record, default=Path(run).name) for record, run in zip(records, args.runs)]
    if name == "figure5" and not analysis.vorticity_scales(series[0]):
        raise _cli_error(f"{args.runs[0]}: the run has no vorticity fields ({labels[0]}); figure5 needs a run of the method")
    options = {"frames": args.frames or _default_frames(name, series)}
    if args.panel_size:
        options["panel_size"] = args.panel_size
    colour = {"cmap": args.cmap} if args.cmap else {}
    if name == "figure5":
        return figures.figure5(series[0], bounds=domain, **options, **colour)
    if name == "figure4":
        return figures.figure4(series[0], analysis.read_run(args.runs[0], kernels=True), bounds=domain, **options, **colour)
    if name == "figure3":
        return figures.figure3(*series, labels=labels, bounds=domain, **options, **colour)
    obstacles = analysis.read_obstacles(args.runs[-1])
    if name == "figure7":
        return surface_figures.figure7(*series, labels=labels, domain=domain, obstacles=obstacles, **options)
    emitters = next((r["scene"].get("emitters", []) for r in records if r.get("scene")), [])
    return surface_figures.figure8(*series, labels=labels, domain=domain, obstacles=obstacles, emitters=emitters, **options)


def _same_folder(a: str, b: str) -> bool:
    try:
        return Path(a).samefile(b)
    except OSError:
        return Path(a).resolve() == Path(b).resolve()


def _default_frames(name: str, series: list) -> list[int]:
    """The paper's frames for figure ``name``, scaled to the shortest run's last frame where they do not exist (said on stderr)."""
    from . import analysis, figure_layout

    last = min(max(analysis.frame_numbers(s), default=0) for s in series)
    frames, scaled = figure_layout.default_frames(name, last)
    if scaled:
        paper = ", ".join(map(str, figure_layout.PAPER_FRAMES[name]))
        print(f"turbsph: {name}: the run's last frame is {last}; showing frames {', '.join(map(str, frames))} "
              f"(the paper's {paper} scaled to it; --frames chooses others)", file=sys.stderr)
    return frames


def figure_output(args) -> Path:
    """Where a ``figure`` command writes (``--out`` or ``NAME.png`` in the current folder)."""
    out = Path(args.out) if args.out else Path(f"{args.name}.png")
    if out.suffix.lower() not in (".png", ".pdf"):
        raise _cli_error(f"--out {out}: expected a .png or .pdf file name")
    return out


def _figure(args) -> list[Path]:
    out = figure_output(args)
    result = build_figure(args)
    out.parent.mkdir(parents=True, exist_ok=True)
    return result.save(out, pdf=args.pdf)
