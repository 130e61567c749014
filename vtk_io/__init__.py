"""VTK output of turbsph: per-frame ``.vtu`` files, a ``.pvd`` index, obstacles and domain walls, reading back.

This package never imports ``solver`` or Warp; it consumes any object shaped
like ``turbsph.solver.frame.Frame``. Modules: ``frame_writer`` (the background series writer),
``encode`` (numpy to VTK XML), ``atomic_files`` (temporary file, then rename), ``series`` (the
``.pvd`` index), ``obstacles`` and ``walls`` (static surfaces), ``reader``, ``write_error``.
"""

from .frame_writer import FrameWriter
from .obstacles import write_obstacles
from .reader import Series, read_series
from .series import SeriesEntry, read_pvd, write_pvd
from .walls import domain_walls_file_stem, domain_walls_mesh, wall_faces
from .write_error import FrameWriteError

__all__ = [
    "FrameWriteError",
    "FrameWriter",
    "Series",
    "SeriesEntry",
    "read_pvd",
    "read_series",
    "domain_walls_file_stem",
    "domain_walls_mesh",
    "wall_faces",
    "write_obstacles",
    "write_pvd",
]
