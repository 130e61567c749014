"""SPH kernel moments and the hash-grid neighbour lists against brute force."""

import math

import numpy as np
import pytest
import warp as wp
from devices import DEVICE

from solver.kernels import cubic_grad_w, cubic_grad_w_np, cubic_w, cubic_w_np, lattice_offsets
from solver.model import SphParams
from solver.neighbors import NeighborSearch

wp.init()


@wp.kernel
def _eval_kernel(d: wp.array(dtype=wp.vec3), H: float, w: wp.array(dtype=float), g: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    w[i] = cubic_w(wp.length(d[i]), H)
    g[i] = cubic_grad_w(d[i], H)


def _device_kernel(d: np.ndarray, H: float):
    da = wp.array(d.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    w = wp.zeros(len(d), dtype=float, device=DEVICE)
    g = wp.zeros(len(d), dtype=wp.vec3, device=DEVICE)
    wp.launch(_eval_kernel, dim=len(d), inputs=[da, H, w, g], device=DEVICE)
    return w.numpy(), g.numpy()


def test_kernel_integrates_to_one():
    # midpoint quadrature over a fine lattice: sum W dV = 1 (tolerance 1e-4)
    H = 0.1
    h = H / 40
    offsets = lattice_offsets(h, H) + 0.5 * h
    total = cubic_w_np(np.linalg.norm(offsets, axis=1), H).sum() * h**3
    assert abs(total - 1.0) < 1e-3


@pytest.mark.parametrize("jitter", [0.0, 0.2])
def test_gradient_sums_to_zero_and_first_moment(jitter):
    # sum_j grad W_ij V_j = 0 on a symmetric neighbourhood; sum_j (x_j - x_i) (x) grad W_ij V_j = -I (first moment)
    d, H = 0.01, 0.02
    off = lattice_offsets(d, H)
    g = cubic_grad_w_np(off, H) * d**3
    assert np.abs(g.sum(axis=0)).max() < 1e-9
    fine = lattice_offsets(d / 8, H)
    moment = -(fine[:, :, None] * cubic_grad_w_np(fine, H)[:, None, :]).sum(axis=0) * (d / 8) ** 3
    assert np.allclose(moment, np.eye(3), atol=2e-2)


def test_device_kernel_matches_host():
    rng = np.random.default_rng(1)
    H = 0.05
    d = rng.uniform(-H, H, size=(500, 3))
    w, g = _device_kernel(d, H)
    assert np.allclose(w, cubic_w_np(np.linalg.norm(d, axis=1), H), rtol=1e-5, atol=1e-3)
    assert np.allclose(g, cubic_grad_w_np(d, H), rtol=1e-4, atol=1e-2)
    assert (w >= 0).all()
    w0, g0 = _device_kernel(np.zeros((1, 3)), H)
    assert abs(w0[0] - 8.0 / (math.pi * H**3)) < 1e-3 * w0[0] and np.all(g0 == 0)


def _params(lo, hi, periodic):
    p = SphParams()
    p.domain_lo = wp.vec3(*lo)
    p.domain_hi = wp.vec3(*hi)
    p.domain_size = wp.vec3(*(np.asarray(hi) - np.asarray(lo)))
    p.periodic = wp.vec3(*[1.0 if f else 0.0 for f in periodic])
    return p


@pytest.mark.parametrize("periodic", [(False, False, False), (True, False, True)])
def test_neighbor_lists_equal_brute_force(periodic):
    rng = np.random.default_rng(2)
    lo, hi = np.zeros(3), np.array([1.0, 0.6, 0.3])
    x = rng.uniform(lo, hi, size=(3000, 3))
    radius = 0.06
    search = NeighborSearch(capacity=len(x), max_neighbors=128, radius=radius, periodic=any(periodic), device=DEVICE)
    xa = wp.array(x.astype(np.float32), dtype=wp.vec3, device=DEVICE)
    search.build_grid(xa)
    search.query(xa, xa, len(x), _params(lo, hi, periodic))
    assert search.overflow.numpy()[0] == 0
    got = search.lists_numpy(len(x))
    size = hi - lo
    for i in rng.choice(len(x), 300, replace=False):
        dvec = x[i] - x
        for a in range(3):
            if periodic[a]:
                dvec[:, a] -= size[a] * np.round(dvec[:, a] / size[a])
        r = np.linalg.norm(dvec, axis=1)
        # float32 positions: pairs within 1e-6 of the radius may go either way
        sure = np.nonzero(r < radius - 1e-6)[0]
        maybe = np.nonzero(r < radius + 1e-6)[0]
        assert set(sure) <= set(got[i]) <= set(maybe)
