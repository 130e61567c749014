"""``turbsph bench ...``: the benchmarks' subcommands, one table (name, module, help).

Each benchmark module has ``add_arguments(parser)`` and ``run(args) -> exit code``.
"""

from __future__ import annotations

import argparse
import importlib

#: subcommand -> (module, entry function, help)
COMMANDS = {
    "accuracy": ("pipelines.bench_accuracy", "run", "run time against error for the validation cases"),
    "speed": ("pipelines.bench_speed", "run_sweep", "particle-steps/s, per-pass time and memory per particle over scene sizes"),
    "poisson": ("pipelines.bench_poisson", "run_from_args", "instant-kernel generation time against particle count (O(N) check)"),
    "long-run": ("pipelines.bench_long_run", "run_from_args", "run a scene N steps; energy and health per frame"),
    "stability": ("pipelines.bench_stability", "run_from_args", "largest stable CFL per solver and turbulence setting; safe confinement range"),
}


def add_bench_commands(sub, parser_class=argparse.ArgumentParser) -> None:
    """Add ``bench`` and its subcommands to the CLI's subparsers ``sub``."""
    bench = sub.add_parser("bench", help="benchmarks: accuracy against references, speed, stability")
    bench_sub = bench.add_subparsers(dest="bench", parser_class=parser_class)
    for name, (module, _, text) in COMMANDS.items():
        importlib.import_module(module).add_arguments(bench_sub.add_parser(name, help=text))


def run_bench_command(args) -> int:
    """Run the benchmark ``args.bench`` names; its exit code."""
    module, entry, _ = COMMANDS[args.bench]
    return getattr(importlib.import_module(module), entry)(args)
