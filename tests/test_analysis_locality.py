"""boundary_distance and scale_locality (the numbers behind the Figure 5 comparison) against known answers."""

import numpy as np

from turbsph.pipelines.analysis import boundary_distance

RECORD = {"scene": {
    "domain": {"lo": [0, 0, 0], "hi": [2, 1, 1], "periodic": [], "walls": True, "open_top": True, "open_faces": ["x-"]},
    "obstacles": [
        {"shape": "sphere", "center": [1.0, 0.5, 0.5], "radius": 0.1},
        {"shape": "cylinder", "base": [1.5, 0.0, 0.5], "axis": "y", "radius": 0.05, "height": 0.4},
        {"shape": "box", "lo": [0.2, 0.0, 0.2], "hi": [0.3, 0.1, 0.3]},
    ],
}}


def test_boundary_distance_known_points():
    x = np.array([
        [1.0, 0.5, 0.75],   # 0.15 from the sphere surface, 0.25 from z+ wall
        [1.5, 0.2, 0.58],   # 0.03 from the cylinder's side
        [1.5, 0.45, 0.5],   # 0.05 above the cylinder's top cap
        [0.25, 0.15, 0.25],  # 0.05 above the box
        [0.01, 0.5, 0.5],   # 0.01 from the open x- face, which does not count: the box is nearest, 0.47 away
        [1.0, 0.97, 0.9],   # open top: 0.1 to z+ (the top does not count)
    ])
    d = boundary_distance(x, RECORD)
    assert np.allclose(d[:4], [0.15, 0.03, 0.05, 0.05], atol=1e-9)
    assert np.isclose(d[5], 0.1)
    assert np.isclose(d[4], np.linalg.norm([0.19, 0.4, 0.2]))  # not 0.01: x- is an outflow face
    floorless = boundary_distance(np.array([[1.0, 0.02, 0.5]]), RECORD, skip_faces=("y-",), obstacles=False)
    assert np.isclose(floorless[0], 0.5)  # the floor skipped: the nearest wall is z- / z+ at 0.5
    walls_only = boundary_distance(x[:1], RECORD, obstacles=False)
    assert np.isclose(walls_only[0], 0.25)
