"""Particle sources (disk emitters) and removal through open faces, with slot reuse.

An emitter shoots lattice layers of particles along its axis: one layer (the
disk sampled on a square lattice of the scene's spacing d) every d / speed
seconds, so consecutive layers sit one spacing apart and no two new particles
overlap. A layer emitted a fraction of a step late is placed where it would
have been (offset along the axis by speed x lateness). New particles take the
next free slots of the preallocated state and new, never reused ``id`` values.

Particles that cross an open face by more than the kernel support are removed
once per frame by a stable compaction on the device (prefix scan of a keep
mask, then a scatter of every per-particle array), so long stream runs keep a
bounded particle count and the order of the survivors is preserved.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import warp as wp

from .scene import Emitter, Scene


def disk_lattice(center, direction, radius: float, spacing: float) -> np.ndarray:
    """Points of a square lattice (spacing d) inside a disk normal to ``direction``."""
    n = np.asarray(direction, dtype=np.float64)
    n = n / np.linalg.norm(n)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    k = int(math.ceil(radius / spacing)) + 1
    offsets = (np.arange(-k, k + 1) + 0.5) * spacing
    a, b = np.meshgrid(offsets, offsets, indexing="ij")
    inside = a**2 + b**2 <= radius**2
    return np.asarray(center, dtype=np.float64) + a[inside][:, None] * e1 + b[inside][:, None] * e2


def emission_rate(em: Emitter, spacing: float) -> float:
    """Particles per second of one emitter."""
    return len(disk_lattice(em.center, em.unit_direction, em.radius, spacing)) * em.speed / spacing


def emitted_by(em: Emitter, spacing: float, t: float) -> int:
    """Particles an emitter has emitted by time t (layers at start + k d / speed, k = 0, 1, ...)."""
    if t < em.start:
        return 0
    layer = len(disk_lattice(em.center, em.unit_direction, em.radius, spacing))
    t_end = min(t, em.stop)
    return layer * (int(math.floor((t_end - em.start) * em.speed / spacing + 1e-9)) + 1)


def required_capacity(scene: Scene, initial_count: int, spacing: float) -> int:
    """Slots for the initial fluid plus everything the emitters can emit over the run (``spacing``: the model's d)."""
    if scene.particles.capacity:
        return scene.particles.capacity
    t_end = scene.output.frames / scene.output.frame_rate
    return initial_count + sum(emitted_by(em, spacing, t_end) for em in scene.emitters)


@wp.kernel
def emit_layer(
    layer: wp.array(dtype=wp.vec3),
    velocity: wp.vec3,
    lateness_offset: wp.vec3,
    first_slot: int,
    first_id: int,
    rest_density: float,
    x: wp.array(dtype=wp.vec3),
    v_half: wp.array(dtype=wp.vec3),
    v_half_prev: wp.array(dtype=wp.vec3),
    u: wp.array(dtype=wp.vec3),
    accel: wp.array(dtype=wp.vec3),
    accel_prev: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    pressure: wp.array(dtype=float),
    ids: wp.array(dtype=wp.int32),
):
    k = wp.tid()
    s = first_slot + k
    x[s] = layer[k] + lateness_offset
    v_half[s] = velocity
    v_half_prev[s] = velocity
    u[s] = velocity
    accel[s] = wp.vec3(0.0)
    accel_prev[s] = wp.vec3(0.0)
    rho[s] = rest_density
    pressure[s] = 0.0
    ids[s] = first_id + k


@wp.kernel
def enforce_nozzle(
    x: wp.array(dtype=wp.vec3),
    v_half: wp.array(dtype=wp.vec3),
    center: wp.vec3,
    direction: wp.vec3,
    radius: float,
    length: float,
    velocity: wp.vec3,
):
    """Particles in the nozzle (the disk extruded ``length`` downstream) move at the emission velocity.

    The first layers then leave the emitter exactly one spacing apart even when
    the stream ahead pushes back (without it, the stream's pressure slowed the
    last layers and new layers were placed into them).
    """
    i = wp.tid()
    r = x[i] - center
    s = wp.dot(r, direction)
    if s > -0.5 * length and s < length:
        if wp.length(r - s * direction) <= radius:
            v_half[i] = velocity


@wp.kernel
def keep_mask(x: wp.array(dtype=wp.vec3), lo: wp.vec3, hi: wp.vec3, open_lo: wp.vec3, open_hi: wp.vec3, margin: float, keep: wp.array(dtype=wp.int32)):
    """keep = 0 for particles beyond an open face by more than ``margin``."""
    i = wp.tid()
    p = x[i]
    k = int(1)
    for a in range(3):
        if open_lo[a] > 0.0 and p[a] < lo[a] - margin:
            k = 0
        if open_hi[a] > 0.0 and p[a] > hi[a] + margin:
            k = 0
    keep[i] = k


@dataclass
class _Source:
    settings: Emitter
    layer: wp.array
    layer_count: int
    velocity: tuple
    next_time: float
    interval: float


class ParticleSources:
    """Emission and removal for one simulation; host bookkeeping of emitted / removed totals."""

    @staticmethod
    def bytes_per_particle(scene: Scene) -> int:
        """Device bytes per slot: the outflow compaction's keep mask and slots, where the scene has an open face."""
        return 2 * 4 if (scene.domain.open_faces or scene.domain.open_top) else 0

    def __init__(self, scene: Scene, spacing: float, state, device):
        self.scene = scene
        self.spacing = spacing
        self.state = state
        self.device = device
        d = spacing
        self.sources: list[_Source] = []
        for em in scene.emitters:
            pts = disk_lattice(em.center, em.unit_direction, em.radius, d)
            self.sources.append(
                _Source(
                    settings=em,
                    layer=wp.array(pts.astype(np.float32), dtype=wp.vec3, device=device),
                    layer_count=len(pts),
                    velocity=tuple(em.speed * c for c in em.unit_direction),
                    next_time=em.start,
                    interval=d / em.speed,
                )
            )
        open_lo, open_hi = scene.domain.open_mask()
        self.open_lo = wp.vec3(*[1.0 if f else 0.0 for f in open_lo])
        self.open_hi = wp.vec3(*[1.0 if f else 0.0 for f in open_hi])
        self.removes = any(open_lo) or any(open_hi)
        self.next_id = state.count
        self.emitted = 0
        self.removed = 0
        self.capacity_reached = False
        if self.removes:
            cap = state.capacity
            self.keep = wp.zeros(cap, dtype=wp.int32, device=device)
            self.slot = wp.zeros(cap, dtype=wp.int32, device=device)
        self.reorder = None  # solver.reorder.ParticleReorder, set by the simulation: permutes every carried array

    @property
    def active(self) -> bool:
        return bool(self.sources) or self.removes

    def emit_due(self, t: float, rest_density: float) -> None:
        """Emit every layer whose time has come by simulated time t."""
        s = self.state
        for src in self.sources:
            em = src.settings
            while src.next_time <= t + 1e-12 and src.next_time <= em.stop:
                if s.count + src.layer_count > s.capacity:
                    self.capacity_reached = True
                    src.next_time = math.inf
                    break
                late = t - src.next_time
                offset = wp.vec3(*[v * late for v in src.velocity])
                wp.launch(
                    emit_layer,
                    dim=src.layer_count,
                    inputs=[src.layer, wp.vec3(*src.velocity), offset, s.count, self.next_id, rest_density,
                            s.x, s.v_half, s.v_half_prev, s.u, s.accel, s.accel_prev, s.rho, s.pressure, s.ids],
                    device=self.device,
                )
                s.count += src.layer_count
                self.next_id += src.layer_count
                self.emitted += src.layer_count
                src.next_time += src.interval

    def enforce_nozzles(self, nozzle_length: float) -> None:
        """Hold the particles inside each emitter's nozzle at its velocity (a pass before drift)."""
        s = self.state
        for src in self.sources:
            em = src.settings
            wp.launch(
                enforce_nozzle,
                dim=s.count,
                inputs=[s.x, s.v_half, wp.vec3(*em.center), wp.vec3(*em.unit_direction), em.radius + 0.25 * self.spacing, nozzle_length, wp.vec3(*src.velocity)],
                device=self.device,
            )

    def remove_outflow(self, margin: float) -> int:
        """Compact away particles beyond open faces (once per frame; one host read of the new count)."""
        s = self.state
        n = s.count
        if not self.removes or n == 0:
            return 0
        dom = self.scene.domain
        wp.launch(keep_mask, dim=n, inputs=[s.x, wp.vec3(*dom.lo), wp.vec3(*dom.hi), self.open_lo, self.open_hi, margin, self.keep], device=self.device)
        wp.utils.array_scan(self.keep[:n], self.slot[:n], inclusive=False)
        kept = int(self.slot[n - 1 : n].numpy()[0] + self.keep[n - 1 : n].numpy()[0])  # read two ints, not two arrays
        if kept == n:
            return 0
        self.reorder.compact(self.keep, self.slot, n, kept)
        s.count = kept
        self.removed += n - kept
        return n - kept
