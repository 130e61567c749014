"""Frame snapshots that do not stall the step: device arrays copied into pinned host buffers, asynchronously.

On a CUDA device :meth:`SnapshotStaging.copy` enqueues one device-to-host copy
per field on the device's stream into a slot of page-locked (pinned) buffers,
records an event and returns at once; the solver keeps launching steps, which
the stream orders after the copies. The consumer (the frame writer's thread)
waits on the event, copies the fields out of the slot and gives the slot back.
Two slots; a third snapshot while both are unread is copied synchronously instead (never a wait).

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
        self._lock = threading.Lock()
        self._names: tuple = ()

    def copy(self, arrays: dict, count: int, timing=None) -> "SnapshotClaim":
        """Start copying the first ``count`` entries of each device array into a free slot.

        With no free slot (two snapshots still unread) the copy is made synchronously into new host arrays
        instead of waiting: a caller that holds its snapshots can never block itself. ``timing``: a pair of
        CUDA timing events recorded around the copies (benchmarks).
        """
        stream = self.device.stream if self.device.is_cuda else None  # the copies run on it, behind the queued steps
        slot = self._acquire(arrays) if stream is not None else None
        if timing is not None and stream is not None:
            stream.record_event(timing[0])
        if slot is None:
            claim = SnapshotClaim({name: a.numpy()[:count].copy() for name, a in arrays.items()})
        else:
            try:
                for name, a in arrays.items():
                    if count:
                        wp.copy(slot.arrays[name], a, count=count)
                stream.record_event(slot.event)
            except BaseException:
                self._release(slot)
                raise
            claim = SnapshotClaim(None, staging=self, slot=slot, names=tuple(arrays), count=count)
        if timing is not None and stream is not None:
            stream.record_event(timing[1])
        return claim

    def _acquire(self, arrays: dict):
        """A free slot for these fields, or None when both are held by unread snapshots."""
        names = tuple((name, a.shape[0], a.dtype) for name, a in arrays.items())
        with self._lock:
            if names != self._names:
                if len(self._free) < len(self._slots):
                    return None  # the field set changed while a snapshot is unread: not now
                self._slots = [_Slot(arrays, self.device) for _ in range(self.slot_count)]
                self._free = list(self._slots)
                self._names = names
            return self._free.pop() if self._free else None

    def _release(self, slot: _Slot) -> None:
        with self._lock:
            if slot in self._slots and slot not in self._free:
                self._free.append(slot)


class SnapshotClaim:
    """One snapshot's hold on a staging slot: :meth:`wait` returns the host arrays and frees the slot;
    :meth:`release` frees it unread (a snapshot dropped unresolved). Either may be called more than once."""

    def __init__(self, host, *, staging=None, slot=None, names=(), count=0):
        self._host = host
        self._staging, self._slot, self._names, self._count = staging, slot, names, count
        self._lock = threading.Lock()

    def wait(self) -> dict:
        with self._lock:
            if self._host is None:
                if self._slot is None:
                    raise RuntimeError("the snapshot was released before it was read")
                slot, self._slot = self._slot, None
                try:
                    wp.synchronize_event(slot.event)
                    self._host = {name: slot.arrays[name].numpy()[: self._count].copy() for name in self._names}
                finally:
                    self._staging._release(slot)
            return self._host

    def release(self) -> None:
        with self._lock:
            if self._slot is not None:
                slot, self._slot = self._slot, None
                try:
                    wp.synchronize_event(slot.event)  # the copies must land before the buffers are reused
                finally:
                    self._staging._release(slot)


def vector_magnitude(v: np.ndarray) -> np.ndarray:
    """|v| per row as float32."""
    return np.linalg.norm(v, axis=1).astype(np.float32)
