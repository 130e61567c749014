"""Every solver module compiles for CUDA (sm_90, H100/H200) with Warp's NVRTC, even on this GPU-less CI machine.

CI never sees a GPU; this keeps a CPU-only change from breaking the CUDA build silently.
Runs on the GPU itself are recorded in docs/benchmarks.md.
"""

import importlib

import pytest
import warp as wp

MODULES = [
    "solver.cell_grid",
    "solver.neighbors",
    "solver.density",
    "solver.forces",
    "solver.advection",
    "solver.pressure.wcsph",
    "solver.pressure.pcisph",
    "solver.emitter",
    "solver.reorder",
    "solver.reductions",
    "solver.turbulence.hermite",
    "solver.turbulence.vorticity",
    "solver.turbulence.instant_kernels",
    "solver.turbulence.poisson_disk",
]


def test_every_module_with_kernels_is_listed():
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    with_kernels = {
        ".".join(p.relative_to(root).with_suffix("").parts) for p in (root / "solver").rglob("*.py") if "@wp.kernel" in p.read_text()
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
