"""Every solver module compiles for CUDA (sm_90, H100/H200) with Warp's NVRTC, even on this GPU-less CI machine.

CI never sees a GPU; this keeps a CPU-only change from breaking the CUDA build silently.
Runs on the GPU itself are recorded in docs/benchmarks.md.
"""

import importlib

import pytest
import warp as wp

MODULES = [
    "turbsph.solver.cell_grid",
    "turbsph.solver.neighbors",
    "turbsph.solver.density",
    "turbsph.solver.forces",
    "turbsph.solver.advection",
    "turbsph.solver.boundary",
    "turbsph.solver.pressure.wcsph",
    "turbsph.solver.pressure.pcisph",
    "turbsph.solver.pressure.dfsph",
    "turbsph.solver.emitter",
    "turbsph.solver.reorder",
    "turbsph.solver.reductions",
    "turbsph.solver.turbulence.hermite",
    "turbsph.solver.turbulence.vorticity",
    "turbsph.solver.turbulence.ssv",
    "turbsph.solver.turbulence.instant_kernels",
    "turbsph.solver.turbulence.poisson_disk",
]


def test_every_module_with_kernels_is_listed():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    with_kernels = {
        "turbsph." + ".".join(p.relative_to(root).with_suffix("").parts) for p in (root / "solver").rglob("*.py") if "@wp.kernel" in p.read_text()
    }
    assert with_kernels == set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_module_compiles_for_sm90(name, tmp_path):
    wp.init()
    importlib.import_module(name)
    try:
        wp.compile_aot_module(name, arch=90, module_dir=str(tmp_path))
    except Exception as err:  # no NVRTC in this Warp build
        if "nvrtc" in str(err).lower() or "not available" in str(err).lower():
            pytest.skip(f"Warp cannot compile CUDA here: {err}")
        raise
    assert any(p.name.endswith(".cubin") or p.name.endswith(".ptx") for p in tmp_path.iterdir())


@pytest.mark.parametrize("factory", ["vorticity_walk", "evolve_walk", "confine_walk"])
def test_generated_walks_compile_for_sm90_with_every_term_on(factory, tmp_path):
    """The fused walks are kernel factories (one module per configuration): the all-on variant compiles for sm_90."""
    from turbsph.solver.turbulence import vorticity

    wp.init()
    flags = {"vorticity_walk": 3, "evolve_walk": 4, "confine_walk": 3}[factory]
    kernel = getattr(vorticity, factory)(*([True] * flags))
    try:
        wp.compile_aot_module(kernel.module, arch=90, module_dir=str(tmp_path))
    except Exception as err:  # no NVRTC in this Warp build
        if "nvrtc" in str(err).lower() or "not available" in str(err).lower():
            pytest.skip(f"Warp cannot compile CUDA here: {err}")
        raise
    assert any(p.name.endswith(".cubin") or p.name.endswith(".ptx") for p in tmp_path.iterdir())
