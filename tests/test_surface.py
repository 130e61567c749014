"""The water surface per frame (``turbsph run --surface``, ``turbsph surface RUN_DIR``, ``turbsph.pipelines.surface``).

Skipped where pysplashsurf is not installed (it is optional: ``pip install pysplashsurf``), except the
check that its absence is a one-line error before any work.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from test_cli import QUICK, assert_bad_input, pvd_entries, run_cli

try:
    import pysplashsurf  # noqa: F401
    HAS_SPLASHSURF = True
except ImportError:
    HAS_SPLASHSURF = False

needs_splashsurf = pytest.mark.skipif(not HAS_SPLASHSURF, reason="pysplashsurf is not installed")


@needs_splashsurf
def test_the_surface_of_a_block_of_water_is_its_box():
    """A 10 x 10 x 10 lattice at 2 cm: one closed surface about the block, its area about the box's.

    Broken on purpose (splashsurf's lengths passed in metres, as its docstring says, not in particle radii): no
    particle found a neighbour, every particle became its own sphere (bounds and area off); failed.
    """
    import pyvista as pv

    from turbsph.pipelines.surface import reconstruct

    spacing = 0.02
    axis = (np.arange(10) + 0.5) * spacing
    points = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)
    vertices, triangles = reconstruct(points, spacing=spacing)
    assert vertices.dtype == np.float32 and triangles.dtype == np.int64 and len(triangles) > 100
    mesh = pv.PolyData(vertices.astype(np.float64), np.c_[np.full(len(triangles), 3), triangles].ravel())
    side = 10 * spacing
    assert np.allclose(mesh.bounds, (0, side) * 3, atol=0.75 * spacing), mesh.bounds
    assert 0.7 < mesh.area / (6 * side * side) < 1.3, mesh.area
    assert mesh.n_open_edges == 0, "the surface has holes"
    empty_vertices, empty_triangles = reconstruct(np.zeros((0, 3)), spacing=spacing)
    assert empty_vertices.shape == (0, 3) and empty_triangles.shape == (0, 3)


@needs_splashsurf
def test_run_with_surface_writes_a_surface_series(tmp_path):
    """``turbsph run --surface``: ``quick_surface.pvd`` lists one ``.vtp`` per frame at the frames' times; run.json names
    it; the particle series is still the folder's series; ``turbsph surface RUN_DIR`` keeps the frames it has.

    Broken on purpose (the ``_write_surfaces`` call removed from the end of a run): no surface series, failed.
    """
    import pyvista as pv

    from turbsph.vtk_io import read_series

    out = tmp_path / "surface"
    proc = run_cli("run", QUICK, "--out", out, "--frames", "2", "--device", "cpu", "--surface")
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "surface 3/3" in proc.stderr and f"surface series {out / 'quick_surface.pvd'}" in proc.stderr
    particles, surfaces = pvd_entries(out / "quick.pvd"), pvd_entries(out / "quick_surface.pvd")
    assert [t for t, _ in surfaces] == [t for t, _ in particles]
    assert [f for _, f in surfaces] == [f"quick_surface_{i:06d}.vtp" for i in range(3)]
    last = pv.read(out / surfaces[-1][1])
    water = pv.read(out / particles[-1][1])
    assert last.n_cells > 100 and last.n_open_edges == 0
    assert np.allclose(last.bounds, water.bounds, atol=0.03), (last.bounds, water.bounds)
    assert json.loads((out / "run.json").read_text())["surface_series"] == "quick_surface.pvd"
    assert read_series(out).source.name == "quick.pvd"

    before = (out / surfaces[0][1]).stat().st_mtime_ns
    again = run_cli("surface", out, "--quiet")
    assert again.returncode == 0 and again.stdout.strip() == str(out / "quick_surface.pvd"), again.stderr
    assert (out / surfaces[0][1]).stat().st_mtime_ns == before, "a frame that has its surface is not redone"
    assert_bad_input(run_cli("surface", tmp_path / "nothing"), "no such run folder")


def test_surface_without_pysplashsurf_is_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """Without pysplashsurf, ``--surface`` is a one-line error with the install command, exit 2, nothing written.

    Broken on purpose (``_check_surface_available`` not called at the start): the run simulated its frames first; failed.
    """
    from turbsph.pipelines.cli import main

    monkeypatch.setitem(sys.modules, "pysplashsurf", None)  # import pysplashsurf -> ImportError
    out = tmp_path / "none"
    code = main(["run", str(QUICK), "--out", str(out), "--frames", "1", "--device", "cpu", "--surface"])
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert code == 2 and lines == ["turbsph: error: --surface needs the pysplashsurf package: pip install pysplashsurf"], lines
    assert not out.exists()
