"""The ``turbsph`` command line.

    turbsph run SCENE [--out DIR] [--device cpu|cuda] [--frames N] [--set key.path=value ...] [--conventional]
                      [--overwrite] [--preview] [--quiet] [--checkpoint-every N] [--step-loop auto|graph|host]
    turbsph run --resume RUN_DIR [--frames N] [--device cpu|cuda] [--quiet] [--checkpoint-every N]
    turbsph figure ... | analyze ... | bench ...   (turbsph.pipelines.figure_cli, pipelines.bench)
    turbsph --version

The subcommands are one table, :data:`COMMANDS` (name -> register, run): ``run``
(:mod:`.run_command`), ``surface`` (:mod:`.surface_command`), ``figure`` and ``analyze``
(:mod:`.figure_cli`), ``bench`` (:mod:`.bench`). A run
writes ``RUN_DIR/checkpoint.npz`` every ``--checkpoint-every`` frames (and after
its last frame); ``--resume`` continues a stopped or killed run from it with the
scene stored there and rewrites the frames after it (same frames as an
uninterrupted run: bit-identical on the CPU); ``--resume --frames N`` extends it.
``run.json`` is written when the run starts, after every frame and at the end.
SIGINT and SIGTERM let the frame in progress finish (a second one stops at once).

Exit codes (:mod:`turbsph.pipelines.errors`): 0 success; 1 internal error (a bug: the
one-line message names the exception; set TURBSPH_DEBUG=1 for the traceback); 2
bad input (scene, options, mesh files, output folder, device); 3 the simulation
went unstable (every good frame is kept); 4 output could not be written (disk
full, permissions; earlier frames are kept); 130 stopped by SIGINT; 143 stopped
by SIGTERM. Errors are one line on stderr, never a traceback; warnings are one
line each (``turbsph: warning: ...``).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from typing import Optional, Sequence

from turbsph.pipelines.bench import add_bench_commands, run_bench_command
from turbsph.pipelines.cli_common import one_line, version
from turbsph.pipelines.errors import EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_OK, CliError, OneLineParser
from turbsph.pipelines.figure_cli import add_analyze_command, add_figure_command, run_figure_command
from turbsph.pipelines.run_arguments import add_run_command
from turbsph.pipelines.run_command import cmd_run
from turbsph.pipelines.surface_command import add_surface_command, cmd_surface

_Parser = OneLineParser  # the parser class of every subcommand (usage errors: one line, exit 2)


def _show_warning(message, category, filename, lineno, file=None, line=None):  # warnings.showwarning
    print(f"turbsph: warning: {one_line(message)}", file=sys.stderr)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``); the exit code. Errors are one line on stderr."""
    parser = build_parser()
    debug = os.environ.get("TURBSPH_DEBUG", "") not in ("", "0")
    saved_showwarning = warnings.showwarning
    if not debug:
        warnings.showwarning = _show_warning
    try:
        args = parser.parse_args(argv)
        if args.command in COMMANDS:
            return COMMANDS[args.command][1](args)
        parser.print_help()
        return EXIT_OK
    except CliError as err:
        print(f"turbsph: error: {one_line(err)}", file=sys.stderr)
        return err.code
    except KeyboardInterrupt:
        print("turbsph: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as err:  # a bug: still one line, unless TURBSPH_DEBUG asks for the traceback
        if debug:
            raise
        print(
            f"turbsph: error: internal error: {type(err).__name__}: {one_line(err) or '(no message)'} "
            "(please report it; TURBSPH_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    finally:
        warnings.showwarning = saved_showwarning


def _run_bench(args) -> int:
    """``turbsph bench NAME ...``; ``turbsph bench`` alone prints the CLI's help."""
    if not getattr(args, "bench", None):
        build_parser().print_help()
        return EXIT_OK
    return run_bench_command(args)


# The CLI's subcommands: name -> (register it on the subparsers, run a parsed command -> exit code).
COMMANDS = {
    "run": (add_run_command, cmd_run),
    "bench": (lambda sub: add_bench_commands(sub, _Parser), _run_bench),
    "figure": (add_figure_command, run_figure_command),
    "analyze": (add_analyze_command, run_figure_command),
    "surface": (add_surface_command, cmd_surface),
}


def build_parser() -> argparse.ArgumentParser:
    """The ``turbsph`` parser with every subcommand of :data:`COMMANDS`."""
    parser = _Parser(prog="turbsph", description="SPH water simulation with multi-scale turbulence (Warp).")
    parser.add_argument("--version", action="version", version=f"turbsph {version()}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)
    for register, _ in COMMANDS.values():
        register(sub)
    return parser


if __name__ == "__main__":
    sys.exit(main())
