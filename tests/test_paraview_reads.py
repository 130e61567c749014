"""ParaView (pvpython) opens a series written by vtk_io.FrameWriter."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest
from xvfb import paraview_env

from turbsph.solver.frame import Frame
from turbsph.vtk_io import FrameWriter

PVPYTHON = shutil.which("pvpython")

PV_SCRIPT = """
import json, sys
from paraview.simple import OpenDataFile
reader = OpenDataFile(sys.argv[1])
times = [float(t) for t in reader.TimestepValues]
result = {"reader": reader.GetXMLName(), "times": times,
          "point_arrays": sorted(reader.PointData.keys()), "points": [], "cells": []}
for t in times:
    reader.UpdatePipeline(t)
    info = reader.GetDataInformation()
    result["points"].append(info.GetNumberOfPoints())
    result["cells"].append(info.GetNumberOfCells())
print("RESULT " + json.dumps(result))
"""

POINT_FIELDS = ("velocity", "speed", "density", "pressure", "id",
                "vorticity_normal", "vorticity_normal_magnitude")


def make_frame(index: int, time: float, count: int) -> Frame:
    rng = np.random.default_rng(index)
    velocity = rng.standard_normal((count, 3), dtype=np.float32)
    vorticity = rng.standard_normal((count, 3), dtype=np.float32)
    point_data = {
        "velocity": velocity,
        "speed": np.linalg.norm(velocity, axis=1).astype(np.float32),
        "density": np.full(count, 1000.0, np.float32),
        "pressure": rng.random(count, dtype=np.float32),
        "id": np.arange(count, dtype=np.int32),
        "vorticity_normal": vorticity,
        "vorticity_normal_magnitude": np.linalg.norm(vorticity, axis=1).astype(np.float32),
    }
    return Frame(index, time, 10 * index, rng.random((count, 3), dtype=np.float32),
                 point_data, {"scene": "paraview_check"})


@pytest.mark.skipif(PVPYTHON is None, reason="pvpython (ParaView) is not on PATH")
def test_paraview_opens_the_series(tmp_path):
    times = [0.0, 0.25, 1.0 / 3.0]
    counts = [500, 800, 1300]
    with FrameWriter(tmp_path / "out") as writer:
        for index, (time, count) in enumerate(zip(times, counts)):
            writer.write(make_frame(index, time, count))
    script = tmp_path / "pv_read.py"
    script.write_text(PV_SCRIPT)
    completed = subprocess.run(
        [PVPYTHON, str(script), str(writer.pvd_path)],
        capture_output=True, text=True, timeout=120, env=paraview_env(), cwd=tmp_path,
    )
    assert completed.returncode == 0, completed.stderr[-2000:]
    lines = [line for line in completed.stdout.splitlines() if line.startswith("RESULT ")]
    assert lines, completed.stdout[-2000:] + completed.stderr[-2000:]
    result = json.loads(lines[-1][len("RESULT "):])
    assert result["reader"] == "PVDReader"
    assert result["times"] == times
    assert result["point_arrays"] == sorted(POINT_FIELDS)
    assert result["points"] == counts
    assert result["cells"] == counts
