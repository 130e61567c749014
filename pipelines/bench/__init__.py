"""``turbsph bench ...``: the benchmarks' subcommands, one table (name, module, entry, help).

Each benchmark is a module of this package with an ``add_*arguments(parser)`` and an entry
``run(args) -> exit code``; they share :mod:`turbsph.pipelines.bench.common` (hardware record, JSON,
tables, exit codes). Exit codes: 0 every case ran, 2 bad input (one line), 3 a case failed
(it is in the table and the JSON with its reason).
"""

from __future__ import annotations

import argparse
import importlib

#: subcommand -> (module, argument function, entry function, help)
COMMANDS = {
    "accuracy": ("turbsph.pipelines.bench.accuracy", "add_arguments", "run", "run time against error for the validation cases"),
    "speed": ("turbsph.pipelines.bench.speed", "add_arguments", "run_sweep", "particle-steps/s, per-pass time and memory per particle over scene sizes"),
    "frames": ("turbsph.pipelines.bench.speed", "add_frames_arguments", "run_frames_command",
               "seconds per whole frame of one scene, or its conventional/method pair (Table 1's definition)"),
    "poisson": ("turbsph.pipelines.bench.poisson", "add_arguments", "run", "instant-kernel generation time against particle count (O(N) check)"),
    "long-run": ("turbsph.pipelines.bench.long_run", "add_arguments", "run", "run a scene N steps; energy and health per frame"),
    "stability": ("turbsph.pipelines.bench.stability", "add_arguments", "run", "largest stable CFL per solver and turbulence setting; safe confinement range"),
    "peer": ("turbsph.pipelines.bench.peer", "add_arguments", "run", "the dam break against SPlisHSPlasH (pip install pysplishsplash) on the CPU"),
}


def add_bench_commands(sub, parser_class=argparse.ArgumentParser) -> None:
    """Add ``bench`` and its subcommands to the CLI's subparsers ``sub``."""
    bench = sub.add_parser("bench", help="benchmarks: accuracy against references, speed, stability")
    bench_sub = bench.add_subparsers(dest="bench", parser_class=parser_class)
    for name, (module, arguments, _, text) in COMMANDS.items():
        parser = bench_sub.add_parser(name, help=text, description=text)
        getattr(importlib.import_module(module), arguments)(parser)


def run_bench_command(args) -> int:
    """Run the benchmark ``args.bench`` names; its exit code."""
    module, _, entry, _ = COMMANDS[args.bench]
    return getattr(importlib.import_module(module), entry)(args)
