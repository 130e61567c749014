"""Time-varying device arrays, allocated once at capacity and reused every step."""

from __future__ import annotations

import numpy as np
import warp as wp
from .advection import FLAG_COUNT


class State:
    """Particle state on one device.

    Attributes (all shape (capacity,) on ``device``):
        x [m] vec3 positions x_t;  v_half [m/s] vec3 mid-step velocities u_{t-1/2};
        u [m/s] vec3 velocities at integer time u_t;  accel, accel_prev [m/s^2] vec3 a_t, a_{t-1};
        rho [kg/m^3] density;  pressure [Pa];  ids int32 stable particle ids.
    Scalars (one-element device arrays): sim_time [s] float64, step_count int64,
    dt, dt_prev [s], max_speed [m/s], max_accel [m/s^2], frame_end [s] float64, flags int32[FLAG_COUNT] (solver/advection.py).
    """

    #: arrays a checkpoint stores (everything a later step reads): per-particle vec3, per-particle float, device scalars
    VEC3_FIELDS = ("x", "v_half", "v_half_prev", "u", "accel", "accel_prev")
    FLOAT_FIELDS = ("rho", "pressure")
    SCALAR_FIELDS = ("sim_time", "step_count", "frame_end", "dt", "dt_prev", "max_speed", "max_accel", "flags", "last_step")
    BYTES_PER_PARTICLE = 12 * len(VEC3_FIELDS) + 4 * len(FLOAT_FIELDS) + 4  # + ids

    def __init__(self, capacity: int, device):
        self.capacity = int(capacity)
        self.count = 0
        self.device = device
        z3 = lambda: wp.zeros(self.capacity, dtype=wp.vec3, device=device)  # noqa: E731
        z1 = lambda: wp.zeros(self.capacity, dtype=float, device=device)  # noqa: E731
        self.x = z3()
        self.v_half = z3()
        self.v_half_prev = z3()
        self.u = z3()
        self.accel = z3()
        self.accel_prev = z3()
        self.rho = z1()
        self.pressure = z1()
        self.ids = wp.zeros(self.capacity, dtype=wp.int32, device=device)
        self.sim_time = wp.zeros(1, dtype=wp.float64, device=device)
        self.step_count = wp.zeros(1, dtype=wp.int64, device=device)
        self.frame_end = wp.zeros(1, dtype=wp.float64, device=device)
        self.dt = wp.zeros(1, dtype=float, device=device)
        self.dt_prev = wp.zeros(1, dtype=float, device=device)
        self.max_speed = wp.zeros(1, dtype=float, device=device)
        self.max_accel = wp.zeros(1, dtype=float, device=device)
        self.flags = wp.zeros(FLAG_COUNT, dtype=wp.int32, device=device)
        self.last_step = wp.zeros(1, dtype=wp.int32, device=device)

    def load(self, x: np.ndarray, v: np.ndarray, ids: np.ndarray) -> None:
        n = len(x)
        if n > self.capacity:
            raise ValueError(f"{n} particles exceed the capacity {self.capacity}")
        self.count = n
        self.x.assign(_pad(x.astype(np.float32), self.capacity))
        self.v_half.assign(_pad(v.astype(np.float32), self.capacity))
        self.u.assign(_pad(v.astype(np.float32), self.capacity))
        self.ids.assign(_pad(ids.astype(np.int32), self.capacity))
        speed = float(np.linalg.norm(v, axis=1).max()) if n else 0.0
        self.max_speed.assign(np.array([speed], dtype=np.float32))


def _pad(a: np.ndarray, capacity: int) -> np.ndarray:
    out = np.zeros((capacity,) + a.shape[1:], dtype=a.dtype)
    out[: len(a)] = a
    return out
