"""A series written by ``turbsph run`` opens in every reader a user would use.

One CLI run of ``sample_scenes/quick.toml`` (2 frames), then: VTK's XML reader
frame by frame, pyvista's PVD reader, ``turbsph.vtk_io.read_series``, ParaView's
pvpython, and a headless pvbatch screenshot under Xvfb.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
QUICK = REPO / "sample_scenes" / "quick.toml"
FRAMES = 2
TIMES = [0.0, 0.04, 0.08]  # frame_rate 25
FIELDS = ("velocity", "speed", "density", "pressure", "id")
COMPONENTS = {"velocity": 3, "speed": 1, "density": 1, "pressure": 1, "id": 1}

PVPYTHON = shutil.which("pvpython")
PVBATCH = shutil.which("pvbatch")
from test_cli import run_cli
from xvfb import XVFB, paraview_env, xvfb_server


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """(folder, pvd path, fluid particle count) of one CLI run."""
    out = tmp_path_factory.mktemp("readers") / "quick_run"
    proc = run_cli("run", QUICK, "--out", out, "--frames", FRAMES, "--device", "cpu", "--quiet", timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    record = json.loads((out / "run.json").read_text())
    n = int(record["fluid_particles"])
    assert n > 0
    return out, out / "quick.pvd", n


def frame_files(out: Path) -> list[Path]:
    return [out / f"quick_{i:06d}.vtu" for i in range(FRAMES + 1)]


def check_arrays(arrays: dict, n: int, where: str) -> None:
    """Every field present with n rows, finite, densities plausible, ids a permutation of 0..n-1."""
    for name in FIELDS:
        assert name in arrays, f"{where}: no {name!r} (has {sorted(arrays)})"
        values = np.asarray(arrays[name])
        expected = (n, 3) if COMPONENTS[name] == 3 else (n,)
        assert values.shape == expected, f"{where}: {name} has shape {values.shape}, expected {expected}"
        assert np.isfinite(values).all(), f"{where}: {name} is not finite"
    density = np.asarray(arrays["density"])
    assert 500.0 <= density.min() and density.max() <= 1500.0, f"{where}: density in [{density.min()}, {density.max()}]"
    assert np.array_equal(np.sort(np.asarray(arrays["id"])), np.arange(n)), f"{where}: ids are not a permutation of 0..{n - 1}"
    speed = np.linalg.norm(np.asarray(arrays["velocity"], dtype=np.float64), axis=1)
    assert np.allclose(np.asarray(arrays["speed"]), speed, rtol=1e-4, atol=1e-6), f"{where}: speed != |velocity|"


def test_vtk_xml_reader_reads_every_frame(run):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader

    out, _, n = run
    for i, path in enumerate(frame_files(out)):
        reader = vtkXMLUnstructuredGridReader()
        reader.SetFileName(str(path))
        reader.Update()
        assert reader.GetErrorCode() == 0, path
        grid = reader.GetOutput()
        assert grid.GetNumberOfPoints() == n and grid.GetNumberOfCells() == n, path
        pd = grid.GetPointData()
        arrays = {pd.GetArrayName(k): vtk_to_numpy(pd.GetArray(k)) for k in range(pd.GetNumberOfArrays())}
        check_arrays(arrays, n, f"vtk frame {i}")
        time_array = grid.GetFieldData().GetArray("time")
        assert time_array is not None and abs(time_array.GetValue(0) - TIMES[i]) < 1e-9, path


def test_pyvista_pvd_reader(run):
    import pyvista

    out, pvd, n = run
    reader = pyvista.get_reader(str(pvd))
    assert np.allclose(reader.time_values, TIMES, atol=1e-12), reader.time_values
    for i, t in enumerate(reader.time_values):
        reader.set_active_time_value(t)
        mesh = reader.read()
        block = mesh[0] if isinstance(mesh, pyvista.MultiBlock) else mesh
        assert block.n_points == n, f"frame {i}"
        check_arrays({name: block.point_data[name] for name in block.point_data.keys()}, n, f"pyvista frame {i}")


def test_vtk_io_read_series(run):
    from turbsph.vtk_io import read_series

    out, pvd, n = run
    for source in (pvd, out):  # the .pvd, or the folder holding it
        series = read_series(source)
        assert len(series) == FRAMES + 1
        assert np.allclose(series.times, TIMES, atol=1e-12)
        for i in range(len(series)):
            arrays = series.arrays(i)
            assert arrays["points"].shape == (n, 3)
            check_arrays(arrays, n, f"read_series frame {i}")
            fields = series.field_data(i)
            assert fields["scene"] == "quick" and abs(fields["time"] - TIMES[i]) < 1e-9


PV_READ_SCRIPT = r"""
import json, sys
import numpy as np
from paraview import servermanager
from paraview.simple import OpenDataFile, UpdatePipeline
from vtkmodules.util.numpy_support import vtk_to_numpy

reader = OpenDataFile(sys.argv[1])
times = [float(t) for t in reader.TimestepValues]
frames = []
for t in times:
    reader.UpdatePipeline(t)
    data = servermanager.Fetch(reader)
    if data.IsA("vtkMultiBlockDataSet"):
        data = data.GetBlock(0)
    pd = data.GetPointData()
    arrays = {pd.GetArrayName(k): vtk_to_numpy(pd.GetArray(k)) for k in range(pd.GetNumberOfArrays())}
    frames.append({
        "points": int(data.GetNumberOfPoints()),
        "fields": {name: list(a.shape) for name, a in arrays.items()},
        "finite": {name: bool(np.isfinite(a).all()) for name, a in arrays.items()},
        "density": [float(arrays["density"].min()), float(arrays["density"].max())] if "density" in arrays else None,
        "ids_sorted": np.sort(arrays["id"]).astype(int).tolist() if "id" in arrays else None,
    })
print("RESULT " + json.dumps({"reader": reader.GetXMLName(), "times": times, "frames": frames}))
"""


@pytest.mark.skipif(PVPYTHON is None, reason="pvpython (ParaView) is not on PATH")
def test_paraview_pvpython_reads_every_frame_and_field(run, tmp_path):
    out, pvd, n = run
    script = tmp_path / "pv_read.py"
    script.write_text(PV_READ_SCRIPT)
    proc = subprocess.run([PVPYTHON, str(script), str(pvd)], capture_output=True, text=True, timeout=180, env=paraview_env(), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = [line for line in proc.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, proc.stdout[-2000:] + proc.stderr[-2000:]
    result = json.loads(lines[-1][len("RESULT "):])
    assert result["reader"] == "PVDReader"
    assert np.allclose(result["times"], TIMES, atol=1e-12), result["times"]
    assert len(result["frames"]) == FRAMES + 1
    for i, frame in enumerate(result["frames"]):
        assert frame["points"] == n, f"frame {i}"
        for name in FIELDS:
            expected = [n, 3] if COMPONENTS[name] == 3 else [n]
            assert frame["fields"].get(name) == expected, f"frame {i}: {name} {frame['fields'].get(name)}"
            assert frame["finite"][name], f"frame {i}: {name} not finite"
        assert 500.0 <= frame["density"][0] and frame["density"][1] <= 1500.0, f"frame {i}: {frame['density']}"
        assert frame["ids_sorted"] == list(range(n)), f"frame {i}: ids are not a permutation"


# --------------------------------------------------------------------------- headless screenshot


@pytest.fixture
def xvfb():
    """One Xvfb for the test (see tests/xvfb.py); yields its DISPLAY string."""
    try:
        with xvfb_server(screen="1024x768x24", first_display=90) as display:
            yield display
    except RuntimeError as err:
        pytest.fail(str(err))


PV_SHOT_SCRIPT = r"""
import sys
from paraview.simple import (ColorBy, GetActiveViewOrCreate, GetAnimationScene, OpenDataFile,
                             ResetCamera, SaveScreenshot, Show)
reader = OpenDataFile(sys.argv[1])
scene = GetAnimationScene()
scene.UpdateAnimationUsingDataTimeSteps()
scene.AnimationTime = reader.TimestepValues[-1]
view = GetActiveViewOrCreate("RenderView")
view.ViewSize = [1024, 768]
view.Background = [1.0, 1.0, 1.0]
try:
    view.UseColorPaletteForBackground = 0
except AttributeError:
    pass
view.OrientationAxesVisibility = 0
display = Show(reader, view)
display.SetRepresentationType("Points")
display.PointSize = 6
ColorBy(display, ("POINTS", "speed"))
display.RescaleTransferFunctionToDataRange(True, False)
display.SetScalarBarVisibility(view, True)
view.CameraPosition = [0.4, 0.6, 1.6]
view.CameraFocalPoint = [0.4, 0.2, 0.12]
view.CameraViewUp = [0.0, 1.0, 0.0]
ResetCamera(view)
SaveScreenshot(sys.argv[2], view, ImageResolution=[1024, 768])
print("SHOT OK")
"""


@pytest.mark.skipif(PVBATCH is None or XVFB is None, reason="pvbatch (ParaView) or Xvfb is not on PATH")
def test_pvbatch_screenshot_under_xvfb(run, tmp_path, xvfb):
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkIOImage import vtkPNGReader

    out, pvd, _ = run
    script = tmp_path / "shot.py"
    script.write_text(PV_SHOT_SCRIPT)
    png = tmp_path / "quick.png"
    proc = subprocess.run([PVBATCH, str(script), str(pvd), str(png)], capture_output=True, text=True, timeout=180, env=paraview_env(xvfb), cwd=tmp_path)
    assert proc.returncode == 0 and "SHOT OK" in proc.stdout, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert png.is_file() and png.stat().st_size > 0

    reader = vtkPNGReader()
    reader.SetFileName(str(png))
    reader.Update()
    image = reader.GetOutput()
    width, height, _ = image.GetDimensions()
    assert abs(width - 1024) <= 16 and abs(height - 768) <= 16, (width, height)
    pixels = vtk_to_numpy(image.GetPointData().GetScalars()).astype(np.float64)
    rgb = pixels[:, :3]
    assert rgb.std() > 5.0, f"the screenshot looks blank (pixel std {rgb.std():.2f})"
    # coloured by speed: some pixels are neither white background nor grey
    saturation = rgb.max(axis=1) - rgb.min(axis=1)
    assert (saturation > 40).mean() > 0.001, "no coloured particles in the screenshot"
