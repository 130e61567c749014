"""The shipped ParaView script ``pipelines/paraview/open_series.py`` under pvbatch (headless, Xvfb).

One small CPU run of the quick scene with the method (2 frames); the script
opens it, colours by a vorticity field, writes a screenshot from below and a
state file; pvpython then loads the state as a user's ParaView would.
Skipped only where pvbatch / pvpython or Xvfb is not installed.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
PVBATCH = shutil.which("pvbatch")
PVPYTHON = shutil.which("pvpython")
from test_cli import run_cli
from xvfb import XVFB, paraview_env, xvfb_server
FIELD = "vorticity_normal_magnitude"

needs_paraview = pytest.mark.skipif(PVBATCH is None or XVFB is None, reason="pvbatch (ParaView) or Xvfb is not on PATH")


def script_path() -> Path:
    """Where a user finds the script: next to the installed ``turbsph.pipelines.paraview`` package."""
    proc = subprocess.run([sys.executable, "-c", "import turbsph.pipelines.paraview as p, os; print(os.path.dirname(p.__file__))"],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return Path(proc.stdout.strip()) / "open_series.py"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paraview_script") / "method"
    proc = run_cli("run", REPO / "sample_scenes" / "quick.toml", "--out", out, "--frames", "2", "--device", "cpu", "--quiet",
                   "--set", "turbulence.large.k=1", "--set", "turbulence.normal.k=1", "--set", "turbulence.small.k=0.05",
                   "--set", "turbulence.kernel_output=true", timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def xvfb():
    """One Xvfb for the module (see tests/xvfb.py)."""
    if XVFB is None:
        pytest.skip("Xvfb is not on PATH")
    try:
        with xvfb_server(screen="1280x1024x24", first_display=120) as display:
            yield display
    except RuntimeError as err:
        pytest.fail(str(err))


def test_the_script_ships_in_the_package():
    path = script_path()
    assert path.is_file()
    import ast

    imported = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            imported.add((node.module or "").split(".")[0])
    allowed = {"argparse", "json", "math", "os", "sys", "xml", "paraview", "vtkmodules", "numpy"}  # ParaView's Python has these
    assert imported <= allowed, f"the script must run in ParaView's Python alone: {imported - allowed}"


@needs_paraview
def test_pvbatch_screenshot_and_state(run, tmp_path, xvfb):
    from matplotlib.image import imread

    from turbsph.vtk_io import read_series

    png, state = tmp_path / "below.png", tmp_path / "below.pvsm"
    proc = subprocess.run([PVBATCH, str(script_path()), str(run / "quick.pvd"), "--screenshot", str(png), "--state", str(state),
                           "--field", FIELD, "--size", "640x400", "--view", "below"],
                          capture_output=True, text=True, timeout=240, env=paraview_env(xvfb), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert f"screenshot {png}" in proc.stdout and f"state {state}" in proc.stdout

    image = (imread(png)[:, :, :3] * 255).round()
    assert image.shape[:2] == (400, 640)
    assert image.std() > 5.0, "blank screenshot"
    saturation = image.max(axis=2) - image.min(axis=2)
    assert (saturation > 60).mean() > 0.02, "no coloured particles"
    r, g, b = image[..., 0], image[..., 1], image[..., 2]
    assert ((r > 120) & (r > 1.6 * g) & (r > 1.6 * b)).sum() > 20, "no red (high vorticity) particles"
    assert ((b > 100) & (b > 1.3 * r)).sum() > 200, "no blue (low vorticity) particles"

    # the state file: the series by path relative to the state file, coloured by the field over 0 .. its 99.5th percentile over all
    # frames (the maximum where ParaView's Python has no numpy), camera from below
    series = read_series(run / "quick.pvd")
    values = np.concatenate([series.arrays(i)[FIELD] for i in range(len(series))]).astype(np.float64)
    tops = (float(np.percentile(values, 99.5)), float(values.max()))
    root = ElementTree.parse(state).getroot()
    files = [e.get("value") for p in root.iter("Property") if p.get("name") == "FileName" for e in p.iter("Element")]
    assert not [f for f in files if Path(f).is_absolute()], files
    resolved = {(state.parent / f).resolve() for f in files}
    assert {run / "quick.pvd", run / "quick_kernels.pvd", run / "quick_domain.vtp"} <= resolved, files
    colour_arrays = [e.get("value") for p in root.iter("Property") if p.get("name") == "ColorArrayName" for e in p.iter("Element")]
    assert FIELD in colour_arrays
    luts = [p for p in root.iter("Proxy") if p.get("group") == "lookup_tables"]
    points = {}
    for lut in luts:
        for prop in lut.iter("Property"):
            if prop.get("name") == "RGBPoints":
                values = [float(e.get("value")) for e in prop.iter("Element")]
                points[lut.get("id")] = values[0::4]
    assert any(abs(v[0]) < 1e-9 and min(abs(v[-1] - top) for top in tops) < 1e-4 * tops[1] for v in points.values()), (tops, points)
    camera = {p.get("name"): [float(e.get("value")) for e in p.iter("Element")] for p in root.iter("Property")
              if p.get("name") in ("CameraPosition", "CameraFocalPoint", "CameraViewUp") and p.find("Element") is not None}
    assert camera["CameraPosition"][1] < camera["CameraFocalPoint"][1], "the camera is not below the water"
    assert np.allclose(camera["CameraViewUp"], [0, 0, 1], atol=1e-6)


@needs_paraview
@pytest.mark.skipif(PVPYTHON is None, reason="pvpython is not on PATH")
def test_the_state_file_opens_in_paraview(run, tmp_path, xvfb):
    state = tmp_path / "front.pvsm"
    proc = subprocess.run([PVBATCH, str(script_path()), str(run), "--state", str(state), "--field", "speed", "--view", "front"],
                          capture_output=True, text=True, timeout=240, env=paraview_env(xvfb), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    check = tmp_path / "load.py"
    check.write_text(
        "import sys\n"
        "from paraview import simple\n"
        "simple.LoadState(sys.argv[1])\n"
        "sources = simple.GetSources().values()\n"
        "def file_of(source):\n"
        "    if 'FileName' not in source.ListProperties():\n"
        "        return ''\n"
        "    value = source.GetPropertyValue('FileName')\n"
        "    return str(value if isinstance(value, str) else (value[0] if len(value) else ''))\n"
        "names = sorted(file_of(source).split('/')[-1] for source in sources if file_of(source))\n"
        "reader = [source for source in sources if file_of(source).endswith('/quick.pvd')][0]\n"
        "reader.UpdatePipeline(reader.TimestepValues[-1])\n"
        "print('SOURCES', ','.join(names))\n"
        "print('POINTS', reader.GetDataInformation().GetNumberOfPoints())\n"
        "print('COLOUR', simple.GetDisplayProperties(reader).ColorArrayName[1])\n"
    )
    proc = subprocess.run([PVPYTHON, str(check), str(state)], capture_output=True, text=True, timeout=240, env=paraview_env(xvfb), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if line.split(" ", 1)[0] in ("SOURCES", "POINTS", "COLOUR"))
    assert lines["SOURCES"].split(",") == ["quick.pvd", "quick_domain.vtp", "quick_kernels.pvd"], lines
    assert int(lines["POINTS"]) == 3360 and lines["COLOUR"] == "speed"


@needs_paraview
def test_a_missing_field_is_a_one_line_error(run, tmp_path, xvfb):
    proc = subprocess.run([PVBATCH, str(script_path()), str(run), "--field", "nonexistent"], capture_output=True, text=True,
                          timeout=240, env=paraview_env(xvfb), cwd=tmp_path)
    assert proc.returncode != 0 and "has no point field 'nonexistent'" in proc.stdout + proc.stderr


LOAD_MOVED = """
import sys
from paraview import simple
simple.LoadState(sys.argv[1], **({"data_directory": sys.argv[2]} if len(sys.argv) > 2 else {}))
def file_of(source):
    if "FileName" not in source.ListProperties():
        return ""
    value = source.GetPropertyValue("FileName")
    return str(value if isinstance(value, str) else (value[0] if len(value) else ""))
sources = dict((key[0], source) for key, source in simple.GetSources().items())
reader = [source for source in sources.values() if file_of(source).endswith("quick.pvd")][0]
reader.UpdatePipeline(reader.TimestepValues[-1])
print("POINTS", reader.GetDataInformation().GetNumberOfPoints())
outline = sources["tank outline"]
outline.UpdatePipeline()
print("OUTLINE", outline.GetDataInformation().GetNumberOfCells())
print("TIME", "time" in sources)
view = simple.GetActiveView()
print("CAMERA", *view.CameraPosition, *view.CameraFocalPoint, *view.CameraViewUp)
"""


@needs_paraview
@pytest.mark.skipif(PVPYTHON is None, reason="pvpython is not on PATH")
def test_a_moved_run_folder_still_opens_its_state(run, tmp_path, xvfb):
    """The default view of a dam break is the front (+z side, y up) with the tank outline and a time annotation; the state
    file saved inside the run folder keeps opening after the folder is moved (its data paths are relative): from the
    folder itself (``cd DIR && paraview --state=...``) and from anywhere with ``data_directory``.

    Broken on purpose (``relative_state_paths`` not called): the moved state read 0 points from the old absolute paths
    (the original folder was deleted) and this test failed.
    """
    original = tmp_path / "original"
    shutil.copytree(run, original)
    proc = subprocess.run([PVBATCH, str(script_path()), str(original), "--state", str(original / "view.pvsm")],
                          capture_output=True, text=True, timeout=240, env=paraview_env(xvfb), cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert "front view" in proc.stdout and "colour ranges: frame 3/3" in proc.stdout, proc.stdout
    moved = tmp_path / "elsewhere" / "renamed"
    moved.parent.mkdir()
    shutil.move(str(original), moved)
    script = tmp_path / "load_moved.py"
    script.write_text(LOAD_MOVED)
    for cwd, extra in ((moved, []), (tmp_path, [str(moved)])):
        proc = subprocess.run([PVPYTHON, str(script), str(moved / "view.pvsm"), *extra], capture_output=True, text=True,
                              timeout=240, env=paraview_env(xvfb), cwd=cwd)
        assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
        lines = dict(line.split(" ", 1) for line in proc.stdout.splitlines() if line.split(" ", 1)[0] in ("POINTS", "OUTLINE", "TIME", "CAMERA"))
        assert int(lines["POINTS"]) == 3360, (cwd, proc.stdout[-2000:])
        # the edges of the 6 wall faces of the closed quick tank, 4 each (the faces share no points)
        assert int(lines["OUTLINE"]) == 24 and lines["TIME"] == "True", lines
        camera = [float(v) for v in lines["CAMERA"].split()]
        position, focal, up = camera[0:3], camera[3:6], camera[6:9]
        assert position[2] > focal[2] and abs(position[0] - focal[0]) < 1e-6 and np.allclose(up, [0, 1, 0]), camera
