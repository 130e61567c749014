"""The container of a scene as a surface: the faces of the domain box that are walls.

``domain_walls_mesh`` turns a box (lo, hi) and the faces that have no wall (open
faces, both faces of a periodic axis) into triangles; the CLI writes it once beside
the series with :func:`turbsph.vtk_io.write_obstacles` as ``<scene>_domain.vtp``, so
ParaView and the figures can show the tank. Plain numbers in, numpy out: this
module knows nothing of ``solver``.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

AXES = "xyz"
FACES = tuple(f"{axis}{side}" for axis in AXES for side in "-+")

#: file stem suffix of the domain walls beside a series: ``<scene>_domain.vtp``
DOMAIN_SUFFIX = "_domain"


def domain_walls_file_stem(scene_name: str) -> str:
    """``dam_break`` -> ``dam_break_domain`` (the walls' ``.vtp`` beside the series)."""
    return f"{scene_name}{DOMAIN_SUFFIX}"


def wall_faces(open_faces: Iterable[str] = (), periodic: Iterable[str] = ()) -> list[str]:
    """The faces of the box (``x-`` .. ``z+``) that are walls: all but the open ones and those of periodic axes."""
    open_set, periodic_set = set(open_faces), set(periodic)
    unknown = (open_set - set(FACES)) | (periodic_set - set(AXES))
    if unknown:
        raise ValueError(f"unknown face or axis {sorted(unknown)} (faces are {', '.join(FACES)}; axes x, y, z)")
    return [face for face in FACES if face not in open_set and face[0] not in periodic_set]


def domain_walls_mesh(lo: Sequence[float], hi: Sequence[float], faces: Iterable[str]) -> tuple[np.ndarray, np.ndarray]:
    """Points (4 per face, float32) and triangles (2 per face) of the given faces of the box lo..hi.

    Each face's normal points into the box (towards the water).
    """
    lo_np, hi_np = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    if lo_np.shape != (3,) or hi_np.shape != (3,) or not (hi_np > lo_np).all():
        raise ValueError(f"domain box needs lo < hi on every axis, got lo={list(lo)} hi={list(hi)}")
    points, triangles = [], []
    for face in faces:
        axis, side = AXES.index(face[0]), face[1]
        u, v = [a for a in range(3) if a != axis]
        value = lo_np[axis] if side == "-" else hi_np[axis]
        corners = []
        for cu, cv in ((lo_np[u], lo_np[v]), (hi_np[u], lo_np[v]), (hi_np[u], hi_np[v]), (lo_np[u], hi_np[v])):
            corner = np.empty(3)
            corner[axis], corner[u], corner[v] = value, cu, cv
            corners.append(corner)
        base = len(points)
        points.extend(corners)
        # the corners run counter-clockwise about +axis when (u, v) is (y, z) or (x, y), clockwise for (x, z)
        inward_positive = side == "-"
        right_handed = (u, v) != (0, 2)
        if inward_positive == right_handed:
            triangles += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
        else:
            triangles += [[base, base + 2, base + 1], [base, base + 3, base + 2]]
    return np.asarray(points, np.float32).reshape(-1, 3), np.asarray(triangles, np.int64).reshape(-1, 3)
