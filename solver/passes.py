"""What every component of a step shares: the launcher and the shape of a pass.

A *pass* is ``(name, run)``: ``run()`` enqueues its launches, ``name`` is its row in the per-pass
profile. Components (pressure solvers, the turbulence method, emitters) are *pass providers*: they
own their arrays and return their passes; :class:`~solver.simulation.Simulation` strings them into
the step of the paper's Figure 1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import warp as wp

Pass = tuple[str, Callable[[], None]]


@dataclass(frozen=True)
class Launcher:
    """``launch(kernel, dim, inputs)`` on one device with one CUDA block size."""

    device: object
    block_dim: int = 256

    def __call__(self, kernel, dim: int, inputs: list) -> None:
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.device, block_dim=self.block_dim)


@dataclass
class StepStats:
    """Counters since the last frame (host side)."""

    steps: int = 0
    pressure_iterations: int = 0
    max_density_error: float = 0.0
    wall_seconds: float = 0.0
    pass_seconds: dict = field(default_factory=dict)
