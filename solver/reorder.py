"""Permuting the particle arrays: cell sorting for memory locality, and compaction after outflow.

Every per-particle array that lives from one step to the next (the state of
:class:`turbsph.solver.state.State` and the carried vorticity of each scale) is
gathered through one index array, ``dst[k] = src[order[k]]`` for k < count.
Two orders use it:

* **cell order** (:meth:`ParticleReorder.sort_by_cell`): the fluid cell grid's
  sorted order (solver/cell_grid.py; x fastest), so that particles that
  share a grid cell are adjacent in memory. Neighbour gathers of a warp of
  threads then read a few contiguous runs instead of scattered sectors
  (docs/performance.md).
* **kept order** (:meth:`ParticleReorder.compact`): the particles an outflow
  face did not remove, in their old order (emitter.py decides which).

Arrays rebuilt every step (neighbour lists, PCISPH predictions, the SSV
filter's u_bar and tau, ...) are not permuted: the step that follows a
permutation recomputes them.
"""

from __future__ import annotations

from typing import Callable

import warp as wp

from .cell_grid import CellGrid


@wp.kernel
def kept_order(keep: wp.array(dtype=wp.int32), slot: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32)):
    """order[slot[i]] = i for every kept particle i (slot: the exclusive prefix sum of keep)."""
    i = wp.tid()
    if keep[i] != 0:
        order[slot[i]] = i


@wp.kernel
def gather_vec3(src: wp.array(dtype=wp.vec3), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=wp.vec3)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_float(src: wp.array(dtype=float), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=float)):
    k = wp.tid()
    dst[k] = src[order[k]]


@wp.kernel
def gather_int(src: wp.array(dtype=wp.int32), order: wp.array(dtype=wp.int32), dst: wp.array(dtype=wp.int32)):
    k = wp.tid()
    dst[k] = src[order[k]]


class ParticleReorder:
    """Gathers every carried per-particle array through one order (scratch allocated once, 24 B/particle).

    Parameters
    ----------
    state : solver.state.State
        The particle state; its vec3, float and int arrays are permuted.
    extra_vec3 : callable
        Returns further vec3 per-particle arrays to permute (the turbulence method's carried vorticity).
    extra_float : callable, optional
        Returns further float per-particle arrays to permute (a pressure solver's warm start).
    """

    BYTES_PER_PARTICLE = 12 + 4 + 4 + 4

    def __init__(self, state, extra_vec3: Callable[[], list], device, extra_float: Callable[[], list] = list):
        self.state = state
        self.extra_vec3 = extra_vec3
        self.extra_float = extra_float
        self.device = device
        cap = max(state.capacity, 1)
        self.order = wp.zeros(cap, dtype=wp.int32, device=device)
        self.scratch3 = wp.zeros(cap, dtype=wp.vec3, device=device)
        self.scratch1 = wp.zeros(cap, dtype=float, device=device)
        self.scratchi = wp.zeros(cap, dtype=wp.int32, device=device)
        self.sorts = 0

    def arrays(self) -> tuple[list, list, list]:
        """(vec3, float, int32) arrays that carry particle state from one step to the next."""
        s = self.state
        vec3 = [s.x, s.v_half, s.v_half_prev, s.u, s.accel, s.accel_prev, *self.extra_vec3()]
        return vec3, [s.rho, s.pressure, *self.extra_float()], [s.ids]

    def apply(self, count: int) -> None:
        """Permute the first ``count`` entries of every carried array by ``self.order``."""
        if count <= 0:
            return
        vec3, floats, ints = self.arrays()
        for arrays, kernel, scratch in ((vec3, gather_vec3, self.scratch3), (floats, gather_float, self.scratch1), (ints, gather_int, self.scratchi)):
            for arr in arrays:
                wp.launch(kernel, dim=count, inputs=[arr, self.order, scratch], device=self.device)
                wp.copy(arr, scratch, count=count)

    def sort_by_cell(self, grid: CellGrid, count: int) -> None:
        """Reorder the particles into ``grid``'s cell order; ``grid`` must be built over the current positions
        of exactly ``count`` particles (and is stale afterwards: the next step rebuilds it)."""
        if count <= 1:
            return
        wp.copy(self.order, grid.sorted_ids(), count=count)
        self.apply(count)
        self.sorts += 1

    def compact(self, keep: wp.array, slot: wp.array, count: int, kept: int) -> None:
        """Keep the particles with keep[i] != 0 (slot = exclusive prefix sum of keep), in their order."""
        wp.launch(kept_order, dim=count, inputs=[keep, slot, self.order], device=self.device)
        self.apply(kept)
        if kept < count:  # the freed slots: emission rewrites the state there, but not the carried vorticity or warm starts
            for arr in [*self.extra_vec3(), *self.extra_float()]:
                arr[kept:count].zero_()
