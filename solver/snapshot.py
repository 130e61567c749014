"""Frame snapshots that do not stall the step: device arrays copied into pinned host buffers, asynchronously.

On a CUDA device :meth:`SnapshotStaging.copy` enqueues one device-to-host copy
per field on the device's stream into a slot of page-locked (pinned) buffers,
records an event and returns at once; the solver keeps launching steps, which
the stream orders after the copies. The consumer (the frame writer's thread)
waits on the event, copies the fields out of the slot and gives the slot back.
Two slots: a third snapshot waits until the writer has taken one of them.

On the CPU the device arrays are host memory already; the fields are copied at
once (the state changes with the next step) and nothing waits.
"""

from __future__ import annotations

import threading

import numpy as np
import warp as wp


class _Slot:
    def __init__(self, arrays: dict, device):
        self.arrays = {name: wp.empty(a.shape[0], dtype=a.dtype, device="cpu", pinned=True) for name, a in arrays.items()}
        self.event = wp.Event(device)


class SnapshotStaging:
    """Pinned host buffers for the per-particle output fields of one simulation (allocated on first use).

    Parameters
    ----------
    device : wp.Device
        The simulation's device.
    slots : int
        Snapshots that may be in flight at once (the writer's queue depth).
    """

    def __init__(self, device, slots: int = 2):
        self.device = device
        self.slot_count = slots
        self._slots: list[_Slot] = []
        self._free: list[_Slot] = []
        self._cond = threading.Condition()
        self._names: tuple = ()

    def copy(self, arrays: dict, count: int):
        """Start copying the first ``count`` entries of each device array; returns ``wait()`` -> dict of host arrays.

        ``wait`` blocks until the data are on the host and returns fresh numpy arrays (owned by the caller);
        call it exactly once.
        """
        if not self.device.is_cuda:
            host = {name: a.numpy()[:count].copy() for name, a in arrays.items()}
            return lambda: host
        slot = self._acquire(arrays)
        for name, a in arrays.items():
            if count:
                wp.copy(slot.arrays[name], a, count=count)
        wp.record_event(slot.event)

        def wait():
            try:
                wp.synchronize_event(slot.event)
                return {name: slot.arrays[name].numpy()[:count].copy() for name in arrays}
            finally:
                self._release(slot)

        return wait

    def _acquire(self, arrays: dict) -> _Slot:
        names = tuple((name, a.shape[0], a.dtype) for name, a in arrays.items())
        with self._cond:
            if names != self._names:  # first use, or the field set changed: new buffers once all are back
                while len(self._free) < len(self._slots):
                    self._cond.wait()
                self._slots = [_Slot(arrays, self.device) for _ in range(self.slot_count)]
                self._free = list(self._slots)
                self._names = names
            while not self._free:
                self._cond.wait()
            return self._free.pop()

    def _release(self, slot: _Slot) -> None:
        with self._cond:
            if slot in self._slots:
                self._free.append(slot)
            self._cond.notify_all()

    def pinned_bytes(self) -> int:
        return sum(a.size * wp.types.type_size_in_bytes(a.dtype) for s in self._slots for a in s.arrays.values())


def vector_magnitude(v: np.ndarray) -> np.ndarray:
    """|v| per row as float32."""
    return np.linalg.norm(v, axis=1).astype(np.float32)
