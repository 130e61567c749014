"""Tests of vtk_io: frame series writing, reading back through three readers, errors."""

from __future__ import annotations

import errno
import hashlib
import os
import threading
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest
import pyvista
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkCommonDataModel import VTK_TRIANGLE, VTK_VERTEX
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader, vtkXMLUnstructuredGridReader

from turbsph.solver.frame import Frame
from turbsph.vtk_io import FrameWriteError, FrameWriter, Series, read_series, write_obstacles
from turbsph.vtk_io.atomic_files import temporary_path
from turbsph.vtk_io.series import frame_file_name, read_pvd

VECTOR_FIELDS = ("velocity", "vorticity_large", "vorticity_normal", "vorticity_small")
SCALAR_FIELDS = ("speed", "density", "pressure")
COMPRESSOR_TAGS = {"lz4": 'compressor="vtkLZ4DataCompressor"',
                   "zlib": 'compressor="vtkZLibDataCompressor"',
                   "none": None}
# Times chosen so that a decimal round trip with too few digits would change them.
TIMES = (0.0, 0.1 + 0.2, 1.0 / 3.0)
COUNTS = (1000, 1000, 1234)  # the last count differs, so the vertex-cell cache is rebuilt


def make_frame(index: int, time: float, count: int, seed: int) -> Frame:
    """A synthetic frame with every contract field, random but reproducible."""
    rng = np.random.default_rng(seed)
    point_data: dict[str, np.ndarray] = {}
    for name in VECTOR_FIELDS:
        vectors = rng.standard_normal((count, 3), dtype=np.float32)
        point_data[name] = vectors
        if name != "velocity":
            point_data[f"{name}_magnitude"] = np.linalg.norm(vectors, axis=1).astype(np.float32)
    point_data["speed"] = np.linalg.norm(point_data["velocity"], axis=1).astype(np.float32)
    point_data["density"] = (1000.0 + rng.standard_normal(count)).astype(np.float32)
    point_data["pressure"] = rng.random(count, dtype=np.float32) * 1e4
    point_data["id"] = rng.permutation(count).astype(np.int32)
    point_data["neighbor_count"] = rng.integers(0, 2**40, count, dtype=np.int64)
    return Frame(
        index=index, time=time, step=17 * index + 3,
        positions=rng.random((count, 3), dtype=np.float32),
        point_data=point_data,
        field_data={"scene": "dam_break", "solver": "wcsph", "spacing": 0.025,
                    "kernel_support": 2, "gravity": np.array([0.0, 0.0, -9.81]),
                    "turbulence_terms": ["hermite", "ssv"]},
    )


def make_frames(counts=COUNTS, times=TIMES, first_index: int = 0, seed: int = 0) -> list[Frame]:
    return [make_frame(first_index + k, t, n, seed + k) for k, (t, n) in enumerate(zip(times, counts))]


def expected_arrays(frame: Frame) -> dict[str, np.ndarray]:
    return {"points": frame.positions, **frame.point_data}


def assert_bit_identical(expected: dict[str, np.ndarray], actual: dict[str, np.ndarray]) -> None:
    assert set(actual) == set(expected)
    for name, want in expected.items():
        got = np.asarray(actual[name])
        assert got.dtype == want.dtype, name
        assert got.shape == want.shape, name
        assert got.tobytes() == want.tobytes(), name


def file_digests(folder: Path) -> dict[str, tuple[str, int]]:
    return {path.name: (hashlib.sha256(path.read_bytes()).hexdigest(), path.stat().st_mtime_ns)
            for path in sorted(folder.iterdir())}


def write_series(folder: Path, frames: list[Frame], **options) -> FrameWriter:
    with FrameWriter(folder, **options) as writer:
        for frame in frames:
            writer.write(frame)
    return writer


def pvd_files(folder: Path, series_name: str = "particles") -> list[str]:
    return [entry.file for entry in read_pvd(folder / f"{series_name}.pvd")]


def read_vtk(path: Path):
    reader = vtkXMLUnstructuredGridReader()
    reader.SetFileName(str(path))
    reader.Update()
    return reader.GetOutput()


# --------------------------------------------------------------------------- #
# round trip through three readers
# --------------------------------------------------------------------------- #


@pytest.fixture(scope="module", params=sorted(COMPRESSOR_TAGS))
def written_series(request, tmp_path_factory):
    compressor = request.param
    folder = tmp_path_factory.mktemp(f"series_{compressor}")
    frames = make_frames()
    writer = write_series(folder, frames, compressor=compressor)
    assert writer.frames_written == len(frames)
    return compressor, folder, frames


def test_files_are_appended_raw_uint64(written_series):
    compressor, folder, frames = written_series
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["particles.pvd"] + [frame_file_name("particles", f.index) for f in frames])
    for frame in frames:
        raw = (folder / frame_file_name("particles", frame.index)).read_bytes()
        header, marker, _ = raw.partition(b"<AppendedData")
        assert marker, "no appended data section"
        header_text = header.decode("ascii")
        assert 'type="UnstructuredGrid"' in header_text
        assert 'header_type="UInt64"' in header_text
        assert 'format="appended"' in header_text
        assert 'format="binary"' not in header_text and 'format="ascii"' not in header_text
        assert raw[len(header):].startswith(b'<AppendedData encoding="raw">')
        tag = COMPRESSOR_TAGS[compressor]
        if tag is None:
            assert "compressor=" not in header_text
        else:
            assert tag in header_text


def test_vtk_reader_reads_every_field(written_series):
    _, folder, frames = written_series
    for frame in frames:
        grid = read_vtk(folder / frame_file_name("particles", frame.index))
        n = frame.particle_count
        assert grid.GetNumberOfPoints() == n
        assert grid.GetNumberOfCells() == n
        assert np.all(vtk_to_numpy(grid.GetCellTypes()) == VTK_VERTEX)
        assert np.array_equal(vtk_to_numpy(grid.GetCells().GetConnectivityArray()), np.arange(n))
        actual = {"points": vtk_to_numpy(grid.GetPoints().GetData())}
        point_data = grid.GetPointData()
        for k in range(point_data.GetNumberOfArrays()):
            actual[point_data.GetArrayName(k)] = vtk_to_numpy(point_data.GetArray(k))
        assert_bit_identical(expected_arrays(frame), actual)
        field_data = grid.GetFieldData()
        assert vtk_to_numpy(field_data.GetArray("time")).tolist() == [frame.time]
        assert vtk_to_numpy(field_data.GetArray("step")).tolist() == [frame.step]
        assert field_data.GetAbstractArray("scene").GetValue(0) == "dam_break"
        assert vtk_to_numpy(field_data.GetArray("gravity")).tolist() == [0.0, 0.0, -9.81]


def test_pyvista_pvd_reader_sees_every_time(written_series):
    _, folder, frames = written_series
    reader = pyvista.get_reader(str(folder / "particles.pvd"))
    assert reader.number_time_points == len(frames)
    assert list(reader.time_values) == [frame.time for frame in frames]
    for frame in frames:
        reader.set_active_time_value(frame.time)
        block = reader.read()[0]
        assert isinstance(block, pyvista.UnstructuredGrid)
        assert block.n_points == block.n_cells == frame.particle_count
        actual = {"points": block.points}
        actual.update({name: block.point_data[name] for name in block.point_data.keys()})
        assert_bit_identical(expected_arrays(frame), actual)


def test_read_series_round_trip_and_reads_touch_nothing(written_series):
    _, folder, frames = written_series
    before = file_digests(folder)
    for source in (folder / "particles.pvd", folder):
        series = read_series(source)
        assert isinstance(series, Series)
        assert len(series) == len(frames)
        assert series.times.dtype == np.float64
        assert series.times.tolist() == [frame.time for frame in frames]
        assert [p.name for p in series.files] == [frame_file_name("particles", f.index) for f in frames]
        for i, frame in enumerate(frames):
            assert_bit_identical(expected_arrays(frame), series.arrays(i))
            fields = series.field_data(i)
            assert fields["time"] == frame.time and fields["step"] == frame.step
            assert fields["scene"] == "dam_break" and fields["spacing"] == 0.025
            assert fields["kernel_support"] == 2
            assert fields["turbulence_terms"] == ["hermite", "ssv"]
            assert fields["gravity"].tolist() == [0.0, 0.0, -9.81]
            grid = series.frame(i)
            assert isinstance(grid, pyvista.UnstructuredGrid)
            assert grid.n_cells == frame.particle_count
        assert [grid.n_points for grid in series] == [f.particle_count for f in frames]
    single = read_series(folder / frame_file_name("particles", frames[1].index))
    assert len(single) == 1 and single.times.tolist() == [frames[1].time]
    assert_bit_identical(expected_arrays(frames[1]), single.arrays(0))
    assert file_digests(folder) == before


# --------------------------------------------------------------------------- #
# the index file
# --------------------------------------------------------------------------- #


def test_pvd_is_valid_after_every_frame(tmp_path):
    frames = make_frames(counts=(200,) * 6, times=[k * 0.1 for k in range(6)])
    with FrameWriter(tmp_path, queue_depth=1) as writer:
        assert read_pvd(writer.pvd_path) == []  # an empty but valid index right away
        for k, frame in enumerate(frames):
            writer.write(frame)
            writer.flush()
            root = ElementTree.parse(writer.pvd_path).getroot()
            assert root.get("type") == "Collection"
            times = [float(e.get("timestep")) for e in root.iter("DataSet")]
            assert times == [f.time for f in frames[:k + 1]]
            assert writer.frames_written == k + 1


def test_pvd_never_partial_for_a_concurrent_reader(tmp_path):
    frames = make_frames(counts=(50,) * 30, times=[k * 0.01 for k in range(30)])
    pvd_path = tmp_path / "particles.pvd"
    failures: list[BaseException] = []
    counts: list[int] = []
    done = threading.Event()

    def poll() -> None:
        while not done.is_set():
            try:
                counts.append(len(read_pvd(pvd_path)))
            except FileNotFoundError:
                pass
            except BaseException as exc:  # noqa: BLE001 - reported by the assert below
                failures.append(exc)

    poller = threading.Thread(target=poll)
    poller.start()
    try:
        write_series(tmp_path, frames)
    finally:
        done.set()
        poller.join()
    assert not failures
    assert counts == sorted(counts) and len(read_pvd(pvd_path)) == len(frames)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_append_from_continues_a_series(tmp_path):
    first = make_frames(counts=(300,) * 5, times=[0.0, 0.5, 1.0, 1.5, 2.0])
    write_series(tmp_path, first)
    kept = file_digests(tmp_path)
    resumed = make_frames(counts=(300, 310), times=(1.25, 1.75), first_index=3, seed=99)
    with FrameWriter(tmp_path, append_from=3) as writer:
        assert pvd_files(tmp_path) == [frame_file_name("particles", k) for k in range(3)]
        for frame in resumed:
            writer.write(frame)
    assert writer.frames_written == 2
    series = read_series(tmp_path / "particles.pvd")
    assert series.times.tolist() == [0.0, 0.5, 1.0, 1.25, 1.75]
    for k in range(3):
        name = frame_file_name("particles", k)
        assert file_digests(tmp_path)[name] == kept[name]
        assert_bit_identical(expected_arrays(first[k]), series.arrays(k))
    for k, frame in enumerate(resumed, start=3):
        assert_bit_identical(expected_arrays(frame), series.arrays(k))


def test_append_from_needs_an_existing_index(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        FrameWriter(tmp_path / "new", append_from=4)
    with FrameWriter(tmp_path / "new", append_from=0) as writer:
        writer.write(make_frame(0, 0.0, 10, 0))
    assert pvd_files(tmp_path / "new") == [frame_file_name("particles", 0)]


# --------------------------------------------------------------------------- #
# errors
# --------------------------------------------------------------------------- #


def assert_one_line(error: BaseException, *parts: str) -> None:
    message = str(error)
    assert "\n" not in message
    for part in parts:
        assert part in message, (part, message)


def test_unwritable_folder_is_refused_up_front(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("not a folder")
    for out_dir in (blocker / "sub", blocker):
        with pytest.raises(FrameWriteError) as info:
            FrameWriter(out_dir)
        assert isinstance(info.value, OSError)
        assert_one_line(info.value, "cannot write to output folder", str(out_dir))
    with pytest.raises(FrameWriteError):
        write_obstacles(blocker / "sub", [("box", np.zeros((3, 3)), [[0, 1, 2]])])


def _start_failing_series(folder: Path) -> tuple[FrameWriter, list[Frame], dict]:
    """Write frames 0 and 1 of a five-frame series; return writer, frames, file digests."""
    frames = make_frames(counts=(400,) * 5, times=[0.0, 0.1, 0.2, 0.3, 0.4])
    writer = FrameWriter(folder)
    writer.write(frames[0])
    writer.write(frames[1])
    writer.flush()
    return writer, frames, file_digests(folder)


def _assert_failed_cleanly(folder: Path, digests_before: dict, *, listed: int = 2) -> None:
    after = file_digests(folder)
    for k in range(listed):
        name = frame_file_name("particles", k)
        assert after[name] == digests_before[name], "an earlier frame file was touched"
    assert pvd_files(folder) == [frame_file_name("particles", k) for k in range(listed)]
    for k in range(3, 5):
        assert not (folder / frame_file_name("particles", k)).exists()
    assert not [name for name in after if name.endswith(".tmp")]


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_disk_full_inside_vtk_writer(tmp_path):
    writer, frames, before = _start_failing_series(tmp_path)
    frame2_path = tmp_path / frame_file_name("particles", 2)
    # The temporary file of frame 2 is a symlink to /dev/full: every write gets ENOSPC.
    os.symlink("/dev/full", temporary_path(frame2_path))
    writer.write(frames[2])
    with pytest.raises(FrameWriteError) as info:
        writer.flush()
    assert info.value.errno == errno.ENOSPC and info.value.frame_index == 2
    assert str(info.value) == f"cannot write frame 2 to {frame2_path}: No space left on device"
    for frame in frames[3:]:  # every later write fails too, and nothing is written
        with pytest.raises(FrameWriteError):
            writer.write(frame)
    writer.close()  # already reported: close does not raise it again
    _assert_failed_cleanly(tmp_path, before)
    assert not frame2_path.exists()


def test_failing_rename_is_raised_on_close(tmp_path, monkeypatch):
    writer, frames, before = _start_failing_series(tmp_path)
    frame2_path = tmp_path / frame_file_name("particles", 2)
    real_replace = os.replace

    def failing_replace(src, dst):
        if Path(dst) == frame2_path:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(FrameWriteError) as info:
        for frame in frames[2:]:
            writer.write(frame)
        writer.close()
    writer.close()
    assert_one_line(info.value, f"cannot write frame 2 to {frame2_path}", "No space left on device")
    with pytest.raises(RuntimeError):
        writer.write(frames[4])
    _assert_failed_cleanly(tmp_path, before)
    assert not frame2_path.exists()


def test_failing_index_update_keeps_the_old_index(tmp_path, monkeypatch):
    writer, frames, before = _start_failing_series(tmp_path)
    real_replace = os.replace

    def failing_replace(src, dst):
        if Path(dst).suffix == ".pvd":
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES))
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(FrameWriteError) as info:
        with writer:
            for frame in frames[2:]:
                writer.write(frame)
    assert_one_line(info.value, f"cannot update series index {tmp_path / 'particles.pvd'}",
                    "after frame 2", "Permission denied")
    assert info.value.errno == errno.EACCES
    assert writer.frames_written == 2
    _assert_failed_cleanly(tmp_path, before)


def test_malformed_frames_are_refused_by_write(tmp_path):
    good = make_frame(0, 0.0, 20, 0)
    with FrameWriter(tmp_path) as writer:
        with pytest.raises(ValueError, match="positions"):
            writer.write(Frame(0, 0.0, 0, np.zeros((20, 2), np.float32)))
        with pytest.raises(ValueError, match="velocity"):
            writer.write(Frame(0, 0.0, 0, good.positions, {"velocity": np.zeros((19, 3), np.float32)}))
        with pytest.raises(TypeError, match="settings"):
            writer.write(Frame(0, 0.0, 0, good.positions, {}, {"settings": {"a": 1}}))
        with pytest.raises(ValueError, match="finite"):
            writer.write(Frame(0, float("nan"), 0, good.positions))
        writer.write(good)
    assert writer.frames_written == 1
    with pytest.raises(ValueError, match="compressor"):
        FrameWriter(tmp_path, compressor="lzma")


# --------------------------------------------------------------------------- #
# obstacles
# --------------------------------------------------------------------------- #


def test_write_obstacles(tmp_path):
    box_points = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], np.float32)
    box_triangles = np.array([[0, 1, 3], [0, 3, 2], [4, 7, 5], [4, 6, 7], [0, 5, 1], [0, 4, 5],
                              [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    pole_points = np.random.default_rng(1).random((30, 3))
    pole_triangles = np.random.default_rng(2).integers(0, 30, (40, 3), dtype=np.int32)
    paths = write_obstacles(tmp_path, [("box", box_points, box_triangles),
                                       ("pole", pole_points, pole_triangles)])
    assert [p.name for p in paths] == ["box.vtp", "pole.vtp"]
    for path, points, triangles in zip(paths, (box_points, pole_points),
                                       (box_triangles, pole_triangles)):
        header = path.read_bytes().partition(b"<AppendedData")[0].decode("ascii")
        assert 'header_type="UInt64"' in header and 'format="appended"' in header
        reader = vtkXMLPolyDataReader()
        reader.SetFileName(str(path))
        reader.Update()
        poly = reader.GetOutput()
        got_points = vtk_to_numpy(poly.GetPoints().GetData())
        assert got_points.dtype == points.dtype and got_points.tobytes() == points.tobytes()
        assert poly.GetNumberOfPolys() == len(triangles)
        assert all(poly.GetCellType(k) == VTK_TRIANGLE for k in range(poly.GetNumberOfCells()))
        connectivity = vtk_to_numpy(poly.GetPolys().GetConnectivityArray()).reshape(-1, 3)
        assert np.array_equal(connectivity, triangles)
    with pytest.raises(ValueError, match="outside"):
        write_obstacles(tmp_path, [("bad", box_points, [[0, 1, 8]])])


# --------------------------------------------------------------------------- domain walls


def test_domain_walls_leave_out_open_faces_and_periodic_axes(tmp_path):
    """The box's wall faces: open faces and both faces of a periodic axis left out; every normal points into the box;
    written with write_obstacles and read back by pyvista.

    Broken on purpose (``wall_faces`` ignoring ``periodic``): 10 triangles instead of 6, this test failed.
    """
    import pyvista as pv

    from turbsph.vtk_io import domain_walls_file_stem, domain_walls_mesh, wall_faces, write_obstacles

    assert wall_faces() == ["x-", "x+", "y-", "y+", "z-", "z+"]
    faces = wall_faces(["y+"], ["z"])
    assert faces == ["x-", "x+", "y-"]
    lo, hi = (0.0, 0.0, 0.0), (1.6, 1.0, 0.6)
    points, triangles = domain_walls_mesh(lo, hi, faces)
    assert points.shape == (12, 3) and triangles.shape == (6, 3)
    centre = np.add(lo, hi) / 2
    for a, b, c in points[triangles].astype(np.float64):
        assert np.dot(np.cross(b - a, c - a), centre - a) > 0, "a wall normal points out of the box"
    _, all_triangles = domain_walls_mesh(lo, hi, wall_faces())
    assert len(all_triangles) == 12
    with pytest.raises(ValueError):
        wall_faces(["w+"])
    with pytest.raises(ValueError):
        domain_walls_mesh(hi, lo, faces)
    path, = write_obstacles(tmp_path, [(domain_walls_file_stem("dam_break"), points, triangles)])
    assert path.name == "dam_break_domain.vtp"
    mesh = pv.read(path)
    assert mesh.n_cells == 6 and np.allclose(mesh.bounds, (0.0, 1.6, 0.0, 1.0, 0.0, 0.6))
