"""The record a simulation hands out once per output frame.

`solver` never imports VTK; `vtk_io` never imports Warp. A :class:`Frame` is the
only thing that crosses between them: host numpy arrays plus a few scalars.
"""

from __future__ import annotations

import threading
import weakref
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


class PendingFrame:
    """A frame whose arrays are still on their way from the device (:meth:`Simulation.snapshot`).

    The scalars (``index``, ``time``, ``step``, ``particle_count``) are known at once; :meth:`result`
    waits for the copies and assembles the :class:`Frame` (derived fields such as ``speed`` are computed
    there), so a writer thread can do that work while the solver steps on. ``result`` assembles once, from
    any thread; every call returns that frame or raises what the assembly raised (a non-finite state:
    ``SimulationError``).
    """

    def __init__(self, index: int, time: float, step: int, particle_count: int, assemble, on_drop=None):
        self.index = index
        self.time = time
        self.step = step
        self.particle_count = particle_count
        self._assemble = assemble
        self._frame = None
        self._error = None
        self._lock = threading.Lock()
        if on_drop is not None:  # dropped without result(): give back what the copies hold (a pinned slot)
            weakref.finalize(self, on_drop).atexit = False

    def result(self) -> Frame:
        with self._lock:
            if self._frame is None and self._error is None:
                assemble, self._assemble = self._assemble, None
                try:
                    self._frame = assemble()
                except BaseException as exc:
                    self._error = exc
            if self._error is not None:
                raise self._error
            return self._frame
