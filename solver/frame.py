"""The record a simulation hands out once per output frame.

`solver` never imports VTK; `vtk_io` never imports Warp. A :class:`Frame` is the
only thing that crosses between them: host numpy arrays plus a few scalars.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Frame:
    """One output frame of a particle simulation (host memory, SI units).

    Attributes
    ----------
    index : int
        Output frame number, 0 for the initial state.
    time : float
        Simulated time [s].
    step : int
        Number of solver steps taken so far.
    positions : np.ndarray
        Particle positions [m], shape (n, 3), float32, C-contiguous.
    point_data : dict[str, np.ndarray]
        Per-particle fields by output name (``velocity`` (n, 3), ``speed`` (n,),
        ``density``, ``pressure``, ``id`` (int32/int64), ``vorticity_*``...).
        Every array has n rows.
    field_data : dict[str, object]
        Per-frame metadata written as VTK field data: numbers, strings, or small
        numeric arrays (scene name, solver settings, ...).
    """

    index: int
    time: float
    step: int
    positions: np.ndarray
    point_data: dict[str, np.ndarray] = field(default_factory=dict)
    field_data: dict[str, object] = field(default_factory=dict)

    @property
    def particle_count(self) -> int:
        return int(self.positions.shape[0])
