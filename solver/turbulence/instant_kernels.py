"""Large-scale vorticity with instant kernels (Sections 4.2-4.3).

Once per frame (``regenerate_every``), kernels of radius h_L are generated in the
voxels that hold fluid by parallel Poisson-disk sampling (:mod:`.poisson_disk`),
with the user-given minimum distance. Every step:

    u_L,k   = sum_j w_kj u_j / sum_j w_kj,  rho_L,k likewise,  w_kj = W(|X_k - x_j|, h_L)   (weighted averages, Sec. 4.2)
    V_L,k   = 1 / sum_l W(X_k - X_l, h_L),  m_L,k = rho_L,k V_L,k                             (kernel volume / mass)
    omega_k = -rho_k sum_l m_l (u_k / rho_k^2 + u_l / rho_l^2) x grad W_kl                      (Eq. 5, symmetric form of Price 2009)
    eta_k   = sum_l V_l (|omega_l| - |omega_k|) grad W_kl,  N_k = eta_k / |eta_k|                (Eq. 6)
and back to each particle by Shepard interpolation over the kernels within h_L:
    omega_i^L = sum_k W_ik omega_k / sum_k W_ik,   N_i^L = sum_k W_ik N_k / |...|
The particle then carries omega^L through Eq. 12 like the other scales, and its
large-scale force is k_L epsilon (N_i^L x omega_i^L).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from ..cell_grid import CellGrid, CellGridView, row_range, row_span
from ..kernels import cubic_grad_w, cubic_w
from ..model import SphParams
from ..neighbors import image_active, image_count, image_offset
from ..passes import Launcher, range_safe
from .confinement import confinement_weight
from .normal import curl_of_gradient, gradient_pair, well_conditioned
from .poisson_disk import PoissonDiskSampler


@wp.kernel
def kernel_average_sums(
    kernel_grid: wp.uint64,
    centers: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p: SphParams,
    use_images: int,
    h_large: float,
    sum_u: wp.array(dtype=wp.vec3),
    sum_rho: wp.array(dtype=float),
    sum_w: wp.array(dtype=float),
    sum_offset: wp.array(dtype=wp.vec3),
):
    """Particle i adds w_ki u_i, w_ki rho_i, w_ki and w_ki (x_i - X_k) to every kernel k within h_L (Sec. 4.2's
    weighted averages; the last gives the centroid the average u_L,k belongs to).

    One thread per particle, scattering with atomics, instead of one thread per kernel gathering: a
    kernel holds ~1,000 particles (h_L = 3H), so the gather ran ~1,000-particle loops on only ~1,000
    threads, and the large scale cost ~4x the rest of the step on a GPU.
    """
    i = wp.tid()
    xi = x[i]
    ui = vel[i]
    ri = rho[i]
    for s in range(image_count(use_images)):
        if image_active(s, xi, h_large, p):
            q = xi + image_offset(s, p)
            for k in wp.hash_grid_query(kernel_grid, q, h_large):
                w = cubic_w(wp.length(q - centers[k]), h_large)
                if w > 0.0:
                    wp.atomic_add(sum_u, k, w * ui)
                    wp.atomic_add(sum_rho, k, w * ri)
                    wp.atomic_add(sum_w, k, w)
                    wp.atomic_add(sum_offset, k, w * (q - centers[k]))


@range_safe(min_per_range=16)
@wp.kernel
def kernel_average_gather(
    grid: CellGridView,
    centers: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    vel: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p: SphParams,
    use_images: int,
    h_large: float,
    rest_density: float,
    u_large: wp.array(dtype=wp.vec3),
    rho_large: wp.array(dtype=float),
    offset: wp.array(dtype=wp.vec3),
):
    """The weighted averages of :func:`kernel_average_sums` and :func:`kernel_average_finish` in one pass, one thread per
    kernel gathering the particles within h_L from the fluid's cell grid (``grid``, built at these positions): the same
    pairs and sums in another order, no atomics, so it splits over the CPU's cores (the CPU's path; on CUDA ~1,000
    threads of ~1,000-particle loops were the slow way, see the scatter)."""
    k = wp.tid()
    c = centers[k]
    r2 = h_large * h_large
    su = wp.vec3(0.0)
    sr = float(0.0)
    sw = float(0.0)
    so = wp.vec3(0.0)
    for s in range(image_count(use_images)):
        if image_active(s, c, h_large, p):
            q = c + image_offset(s, p)
            span = row_span(grid, q, h_large)
            for kz in range(span[2], span[3] + 1):
                for ky in range(span[0], span[1] + 1):
                    run = row_range(grid, q, r2, ky, kz)
                    t = run[0]
                    while t < run[1]:
                        j = grid.ids[t]
                        d = x[j] - q
                        if wp.dot(d, d) < r2:
                            w = cubic_w(wp.length(d), h_large)
                            if w > 0.0:
                                su += w * vel[j]
                                sr += w * rho[j]
                                sw += w
                                so += w * d
                        t += 1
    if sw > 0.0:
        u_large[k] = su / sw
        rho_large[k] = sr / sw
        offset[k] = so / sw
    else:
        u_large[k] = wp.vec3(0.0)
        rho_large[k] = rest_density
        offset[k] = wp.vec3(0.0)


@range_safe
@wp.kernel
def kernel_average_finish(
    sum_u: wp.array(dtype=wp.vec3),
    sum_rho: wp.array(dtype=float),
    sum_w: wp.array(dtype=float),
    sum_offset: wp.array(dtype=wp.vec3),
    rest_density: float,
    u_large: wp.array(dtype=wp.vec3),
    rho_large: wp.array(dtype=float),
    offset: wp.array(dtype=wp.vec3),
):
    """u_L,k = sum_j w_kj u_j / sum_j w_kj, rho_L,k likewise, and the centroid offset sum_j w_kj (x_j - X_k) / sum_j w_kj
    (rest density, zero velocity and offset for an empty kernel)."""
    k = wp.tid()
    sw = sum_w[k]
    if sw > 0.0:
        u_large[k] = sum_u[k] / sw
        rho_large[k] = sum_rho[k] / sw
        offset[k] = sum_offset[k] / sw
    else:
        u_large[k] = wp.vec3(0.0)
        rho_large[k] = rest_density
        offset[k] = wp.vec3(0.0)


@range_safe
@wp.kernel
def kernel_volumes(
    kernel_grid: wp.uint64,
    centers: wp.array(dtype=wp.vec3),
    p: SphParams,
    use_images: int,
    h_large: float,
    volume: wp.array(dtype=float),
):
    k = wp.tid()
    c = centers[k]
    s_w = float(0.0)
    for s in range(image_count(use_images)):
        if image_active(s, c, h_large, p):
            q = c + image_offset(s, p)
            for l in wp.hash_grid_query(kernel_grid, q, h_large):
                s_w += cubic_w(wp.length(q - centers[l]), h_large)
    volume[k] = 1.0 / s_w


@range_safe
@wp.kernel
def kernel_vorticity(
    kernel_grid: wp.uint64,
    centers: wp.array(dtype=wp.vec3),
    u_large: wp.array(dtype=wp.vec3),
    rho_large: wp.array(dtype=float),
    offset: wp.array(dtype=wp.vec3),
    volume: wp.array(dtype=float),
    p: SphParams,
    use_images: int,
    h_large: float,
    symmetric: int,
    numerical_viscosity: float,
    vorticity_floor: float,
    omega: wp.array(dtype=wp.vec3),
    valid: wp.array(dtype=float),
    chi: wp.array(dtype=float),
):
    """Eq. 5: omega_k = -rho_k sum_l m_l (u_k/rho_k^2 + u_l/rho_l^2) x grad W_kl (symmetric != 0, the paper's form;
    not zero for a uniform flow on Poisson-disk kernels), else the difference form with the kernel-gradient
    correction, curl(G L^-1) with G = sum_l V_l (u_l - u_k) (x) grad W_kl, L = sum_l V_l (c_l - c_k) (x) grad W_kl over
    the centroids c_k = X_k + offset_k the averages u_L,k belong to: zero for a uniform flow and exact for every
    linear field wherever L is well conditioned (solver/turbulence/normal.py). A kernel whose neighbour kernels
    cannot give a gradient (L ill conditioned: a few neighbours, all in one plane) gets valid = 0 and takes no
    part in Eq. 6's eta or in the interpolation back to the particles. ``chi``: the kernel's rotation dominance
    (solver/turbulence/confinement.py's chi) of G L^-1, 0 where L is ill conditioned (both forms)."""
    k = wp.tid()
    c = centers[k]
    rk = rho_large[k]
    uk = u_large[k] / (rk * rk)
    w = wp.vec3(0.0)
    grad_u = wp.mat33(0.0)
    moment = wp.mat33(0.0)
    for s in range(image_count(use_images)):
        if image_active(s, c, h_large, p):
            q = c + image_offset(s, p)
            for l in wp.hash_grid_query(kernel_grid, q, h_large):
                if l != k or s != 0:
                    d = q - centers[l]
                    g = cubic_grad_w(d, h_large)
                    if symmetric != 0:
                        rl = rho_large[l]
                        w -= (rk * rl * volume[l]) * wp.cross(uk + u_large[l] / (rl * rl), g)
                    grad_u += gradient_pair(u_large[l] - u_large[k], volume[l], g)
                    moment += gradient_pair(offset[l] - offset[k] - d, volume[l], g)
    ok = float(1.0)
    rotation = float(0.0)
    if well_conditioned(moment):
        a = grad_u * wp.inverse(moment)
        rotation = confinement_weight(a, p, numerical_viscosity, vorticity_floor)
        if symmetric == 0:
            w = curl_of_gradient(a)
    elif symmetric == 0:
        w = wp.vec3(0.0)
        ok = 0.0
    omega[k] = w
    valid[k] = ok
    chi[k] = rotation


@range_safe
@wp.kernel
def kernel_direction(
    kernel_grid: wp.uint64,
    centers: wp.array(dtype=wp.vec3),
    omega: wp.array(dtype=wp.vec3),
    valid: wp.array(dtype=float),
    volume: wp.array(dtype=float),
    p: SphParams,
    use_images: int,
    h_large: float,
    direction: wp.array(dtype=wp.vec3),
):
    """eta_k = sum_l V_l (|omega_l| - |omega_k|) grad W_kl over the valid kernels l, normalised (Eq. 6)."""
    k = wp.tid()
    c = centers[k]
    mk = wp.length(omega[k])
    eta = wp.vec3(0.0)
    for s in range(image_count(use_images)):
        if image_active(s, c, h_large, p):
            q = c + image_offset(s, p)
            for l in wp.hash_grid_query(kernel_grid, q, h_large):
                eta += (valid[l] * volume[l] * (wp.length(omega[l]) - mk)) * cubic_grad_w(q - centers[l], h_large)
    le = wp.length(eta)
    if le > 1.0e-12:
        eta = eta / le
    direction[k] = eta


@wp.func
def shepard_store(
    i: int,
    so: wp.vec3,
    sn: wp.vec3,
    sc: float,
    sw: float,
    with_weight: int,
    omega: wp.array(dtype=wp.vec3),
    direction: wp.array(dtype=wp.vec3),
    weight: wp.array(dtype=float),
):
    """Particle i's Shepard averages from the sums sum_k W_ik (omega_k, N_k, chi_k) and sum_k W_ik (zero where no kernel)."""
    c = sc
    if sw > 0.0:
        omega[i] = so / sw
        direction[i] = sn / sw
        c = sc / sw
    else:
        omega[i] = wp.vec3(0.0)
        direction[i] = wp.vec3(0.0)
    if with_weight != 0:
        weight[i] = c


@range_safe
@wp.kernel
def kernels_to_particles(
    kernel_grid: wp.uint64,
    centers: wp.array(dtype=wp.vec3),
    omega_k: wp.array(dtype=wp.vec3),
    direction_k: wp.array(dtype=wp.vec3),
    valid: wp.array(dtype=float),
    x: wp.array(dtype=wp.vec3),
    p: SphParams,
    use_images: int,
    h_large: float,
    chi_k: wp.array(dtype=float),
    with_weight: int,
    omega: wp.array(dtype=wp.vec3),
    direction: wp.array(dtype=wp.vec3),
    weight: wp.array(dtype=float),
):
    """Shepard interpolation of the valid kernels' vorticity and confinement direction to particle i (zero where none),
    and (``with_weight``) of their rotation dominance chi into ``weight``."""
    i = wp.tid()
    xi = x[i]
    so = wp.vec3(0.0)
    sn = wp.vec3(0.0)
    sc = float(0.0)
    sw = float(0.0)
    for s in range(image_count(use_images)):
        if image_active(s, xi, h_large, p):
            q = xi + image_offset(s, p)
            for k in wp.hash_grid_query(kernel_grid, q, h_large):
                w = valid[k] * cubic_w(wp.length(q - centers[k]), h_large)
                so += w * omega_k[k]
                sn += w * direction_k[k]
                if with_weight != 0:
                    sc += w * chi_k[k]
                sw += w
    shepard_store(i, so, sn, sc, sw, with_weight, omega, direction, weight)


@range_safe
@wp.kernel
def kernels_to_particles_rows(
    cells: CellGridView,
    centers: wp.array(dtype=wp.vec3),
    omega_k: wp.array(dtype=wp.vec3),
    direction_k: wp.array(dtype=wp.vec3),
    valid: wp.array(dtype=float),
    x: wp.array(dtype=wp.vec3),
    p: SphParams,
    use_images: int,
    h_large: float,
    chi_k: wp.array(dtype=float),
    with_weight: int,
    omega: wp.array(dtype=wp.vec3),
    direction: wp.array(dtype=wp.vec3),
    weight: wp.array(dtype=float),
):
    """:func:`kernels_to_particles` over a cell grid of the kernels (``cells``, rows cut to the sphere, as the fluid's
    walks) instead of the hash grid: the same kernels within h_L in another order (the CPU's path)."""
    i = wp.tid()
    xi = x[i]
    r2 = h_large * h_large
    so = wp.vec3(0.0)
    sn = wp.vec3(0.0)
    sc = float(0.0)
    sw = float(0.0)
    for s in range(image_count(use_images)):
        if image_active(s, xi, h_large, p):
            q = xi + image_offset(s, p)
            span = row_span(cells, q, h_large)
            for kz in range(span[2], span[3] + 1):
                for ky in range(span[0], span[1] + 1):
                    run = row_range(cells, q, r2, ky, kz)
                    t = run[0]
                    while t < run[1]:
                        k = cells.ids[t]
                        d = q - centers[k]
                        if wp.dot(d, d) < r2:  # most of a row's candidates lie outside: no root, no division for them
                            w = valid[k] * cubic_w(wp.length(d), h_large)
                            so += w * omega_k[k]
                            sn += w * direction_k[k]
                            if with_weight != 0:
                                sc += w * chi_k[k]
                            sw += w
                        t += 1
    shepard_store(i, so, sn, sc, sw, with_weight, omega, direction, weight)


class InstantKernels:
    """Instant kernels of one run: generation (per frame) and the large-scale vorticity (per step)."""

    def __init__(self, *, params: SphParams, model, settings, capacity: int, periodic: bool, device, block_dim: int = 256,
                 launch: Launcher | None = None, numerical_viscosity: float = 0.0, speed_bound: float = 0.0, fluid_grid: CellGrid | None = None):
        self.params = params
        on_cpu = not wp.get_device(device).is_cuda
        # the CPU gathers the kernels' averages from the fluid's cell grid (kernel_average_gather); CUDA scatters
        self.fluid_grid = fluid_grid if on_cpu else None
        self.device = device
        self.block_dim = block_dim  # CUDA threads per block of the per-particle launches
        # range launches on the CPU (solver/passes.py); the per-kernel launches keep Warp's default block size
        self.launch = launch if launch is not None else Launcher(device, block_dim)
        self.radius = settings.kernel_radius_factor * model.support
        self.min_distance = settings.kernel_spacing_factor * self.radius
        self.use_images = 1 if periodic else 0
        self.symmetric = 1 if settings.curl_form == "symmetric" else 0
        self.numerical_viscosity = float(numerical_viscosity)
        self.vorticity_floor = float(speed_bound) / self.radius  # chi_U's epsilon / h_L (0: no bound)
        lo, hi = np.asarray(model.domain_lo), np.asarray(model.domain_hi)
        cell = self.min_distance / np.sqrt(3.0)
        cells = np.prod(np.ceil((hi - lo) / cell))
        self.capacity = int(max(16, min(capacity, cells)))
        self.sampler = PoissonDiskSampler(
            lo=tuple(lo), hi=tuple(hi), min_distance=self.min_distance, voxel_size=model.support, capacity=self.capacity, device=device
        )
        self.grid = wp.HashGrid(64, 64, 64, device=device)
        self.grid.reserve(self.capacity)
        # the CPU also sorts the kernels into cells of h_L: the walk back to the particles by rows (kernels_to_particles_rows)
        self.cells = CellGrid(lo, hi, self.radius, capacity=self.capacity, device=device) if on_cpu else None
        self.u = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.rho = wp.zeros(self.capacity, dtype=float, device=device)
        self.volume = wp.zeros(self.capacity, dtype=float, device=device)
        self.omega = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.direction = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.sum_u = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.sum_rho = wp.zeros(self.capacity, dtype=float, device=device)
        self.sum_w = wp.zeros(self.capacity, dtype=float, device=device)
        self.sum_offset = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.offset = wp.zeros(self.capacity, dtype=wp.vec3, device=device)
        self.valid = wp.zeros(self.capacity, dtype=float, device=device)
        self.chi = wp.zeros(self.capacity, dtype=float, device=device)
        self.count = 0
        self.generations = 0

    def regenerate(self, x: wp.array, n: int, seed: int) -> None:
        """New kernels in the occupied voxels (one host read of the kernel count per call)."""
        self.sampler.sample(x, n, seed=seed)
        self.count = int(self.sampler.count.numpy()[0])
        self.generations += 1
        if self.count == 0:
            return
        centers = self.sampler.samples
        self.grid.build(centers[: self.count], self.radius)
        if self.cells is not None:
            self.cells.build(centers[: self.count])
        self.launch(kernel_volumes, self.count, [self.grid.id, centers, self.params, self.use_images, self.radius, self.volume], block_dim=256)

    def compute(self, x, vel, rho, n: int, omega_out, direction_out, weight_out=None) -> None:
        """Per step: u_L, rho_L from the particles, omega_L (Eq. 5), N_L, and both back to the particles (and the
        kernels' rotation dominance into ``weight_out`` where given)."""
        if self.count == 0:
            omega_out.zero_()
            direction_out.zero_()
            if weight_out is not None:
                weight_out.zero_()
            return
        c = self.sampler.samples
        k = self.count
        p, im, r = self.params, self.use_images, self.radius
        launch = self.launch
        if self.fluid_grid is not None:
            launch(kernel_average_gather, k, [self.fluid_grid.view, c, x, vel, rho, p, im, r, p.rest_density, self.u, self.rho, self.offset])
        else:
            self.sum_u.zero_()
            self.sum_rho.zero_()
            self.sum_w.zero_()
            self.sum_offset.zero_()
            wp.launch(kernel_average_sums, dim=n, inputs=[self.grid.id, c, x, vel, rho, p, im, r, self.sum_u, self.sum_rho, self.sum_w, self.sum_offset],
                      device=self.device, block_dim=self.block_dim)
            launch(kernel_average_finish, k, [self.sum_u, self.sum_rho, self.sum_w, self.sum_offset, p.rest_density, self.u, self.rho, self.offset], block_dim=256)
        launch(kernel_vorticity, k, [self.grid.id, c, self.u, self.rho, self.offset, self.volume, p, im, r, self.symmetric, self.numerical_viscosity, self.vorticity_floor,
                                     self.omega, self.valid, self.chi], block_dim=256)
        launch(kernel_direction, k, [self.grid.id, c, self.omega, self.valid, self.volume, p, im, r, self.direction], block_dim=256)
        with_weight = 0 if weight_out is None else 1
        walk, where = (kernels_to_particles, self.grid.id) if self.cells is None else (kernels_to_particles_rows, self.cells.view)
        launch(walk, n, [where, c, self.omega, self.direction, self.valid, x, p, im, r, self.chi, with_weight, omega_out, direction_out,
                                         weight_out if weight_out is not None else self.chi], block_dim=self.block_dim)

    def centers_numpy(self) -> np.ndarray:
        return self.sampler.samples.numpy()[: self.count].copy()

    def restore(self, count: int, generations: int, centers: np.ndarray, volume: np.ndarray) -> None:
        """Put back checkpointed kernels (centres and volumes) and rebuild their hash grid."""
        self.count = int(count)
        self.generations = int(generations)
        self.sampler.count.assign(np.array([self.count], dtype=np.int32))
        if self.count:
            pad = np.zeros((self.sampler.capacity, 3), dtype=np.float32)
            pad[: self.count] = centers
            self.sampler.samples.assign(pad)
            vol = np.zeros(self.capacity, dtype=np.float32)
            vol[: self.count] = volume
            self.volume.assign(vol)
            self.grid.build(self.sampler.samples[: self.count], self.radius)
            if self.cells is not None:
                self.cells.build(self.sampler.samples[: self.count])
