"""Checkpoints: the whole state of a run in one ``.npz`` file, so a stopped run can go on.

A checkpoint holds :meth:`Simulation.state_dict` (every device array the next
step reads, at the particle count, and the device scalars, emitter bookkeeping,
carried vorticity and instant kernels) plus a JSON record: the scene as run
(:func:`~solver.scene.scene_to_dict` and its ``source_dir``, so mesh files are
found again), the scene file and ``--set`` overrides it came from, the frame it
was taken after, and the device. :func:`restore_simulation` rebuilds the scene
from that record, builds a :class:`Simulation` and loads the state; on the same
device the run then continues bit for bit as if it had never stopped (Warp's
CPU kernels run in a fixed order; on CUDA, atomics may reorder float sums).

The file is written atomically: a hidden temporary file in the same folder,
flushed and fsynced, then ``os.replace`` and an fsync of the folder, so after a
kill or a power cut the folder holds the old checkpoint or the new one, never
a torn file. Arrays are stored with ``allow_pickle=False`` semantics (no Python
objects), and zip CRCs catch a corrupted file on reading.
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Sequence, Union

import numpy as np

CHECKPOINT_FILE = "checkpoint.npz"
FORMAT = 1
_META_KEY = "meta.json"


class CheckpointError(ValueError):
    """A checkpoint is missing, unreadable or does not fit the scene; the message is one line."""


class CheckpointWriteError(OSError):
    """A checkpoint could not be written (disk full, permissions); the old checkpoint is kept.

    ``str(err)`` is the one-line message; ``err.errno`` the OS error number of the cause.
    """

    def __init__(self, message: str, errno_code: Optional[int] = None):
        super().__init__(message)
        self.errno = errno_code


@dataclass
class Checkpoint:
    """A checkpoint read back: its JSON record and the state arrays."""

    path: Path
    meta: dict
    arrays: dict

    @property
    def frame_index(self) -> int:
        return int(self.meta["frame_index"])

    @property
    def time(self) -> float:
        return float(self.meta["time"])


def checkpoint_path(folder: Union[str, os.PathLike]) -> Path:
    """Where the checkpoint of a run folder lives."""
    return Path(folder) / CHECKPOINT_FILE


def write_checkpoint(
    folder: Union[str, os.PathLike],
    sim,
    *,
    scene_file: Optional[str] = None,
    overrides: Sequence[str] = (),
    extra: Optional[dict] = None,
    fsync: bool = True,
) -> Path:
    """Write the checkpoint of ``sim`` (after its current frame) into ``folder``, atomically.

    Parameters
    ----------
    folder : path-like
        The run folder; the file is ``folder/checkpoint.npz``.
    sim : Simulation
        Taken between frames (after ``frame()``), so the frame it names is on disk once the writer has flushed.
    scene_file, overrides :
        Where the scene came from (recorded for the user; resuming uses the stored scene itself).
    extra : dict, optional
        More JSON-able entries for the record.
    fsync : bool
        Flush file and folder to disk before and after the rename.

    Raises
    ------
    CheckpointWriteError
        With a one-line message; the previous checkpoint is left as it was.
    """
    from .scene import scene_to_dict

    final = checkpoint_path(folder)
    arrays = sim.state_dict()
    meta = {
        "format": FORMAT,
        "frame_index": int(sim.frame_index),
        "time": float(arrays["state.sim_time"][0]),
        "step": int(arrays["state.step_count"][0]),
        "particles": int(sim.state.count),
        "device": str(sim.device),
        "scene": scene_to_dict(sim.scene),
        "source_dir": sim.scene.source_dir,
        "scene_file": scene_file,
        "overrides": list(overrides),
    }
    if extra:
        meta.update(extra)
    arrays[_META_KEY] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, final)
        if fsync:
            _fsync_folder(final.parent)
    except OSError as err:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise CheckpointWriteError(f"cannot write checkpoint {final}: {err.strerror or err}", err.errno) from err
    return final


def _fsync_folder(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_checkpoint(path: Union[str, os.PathLike]) -> Checkpoint:
    """Read a checkpoint file, or the checkpoint of a run folder.

    Raises
    ------
    CheckpointError
        One line: no checkpoint there, not a checkpoint, corrupt, or of an unknown format.
    """
    p = Path(path)
    if p.is_dir():
        p = checkpoint_path(p)
    if not p.is_file():
        raise CheckpointError(f"no checkpoint in {p.parent} ({p.name} not found); runs write one every --checkpoint-every frames")
    try:
        with open(p, "rb") as fh:
            raw = fh.read()
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
        meta = json.loads(arrays.pop(_META_KEY).tobytes().decode("utf-8"))
    except KeyError:
        raise CheckpointError(f"{p} is not a turbsph checkpoint (no {_META_KEY} record)") from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, UnicodeDecodeError) as err:
        raise CheckpointError(f"checkpoint {p} cannot be read ({type(err).__name__}: {' '.join(str(err).split())})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {p} has format {meta.get('format') if isinstance(meta, dict) else '?'}; this turbsph reads format {FORMAT}")
    for key in ("frame_index", "time", "scene", "source_dir"):
        if key not in meta:
            raise CheckpointError(f"checkpoint {p} lacks {key!r} in its record")
    return Checkpoint(path=p, meta=meta, arrays=arrays)


def scene_of(ck: Checkpoint):
    """The scene the checkpointed run used (validated again; mesh files are looked up in its source folder)."""
    from .scene import SceneError, scene_from_dict

    try:
        return scene_from_dict(ck.meta["scene"], source_dir=ck.meta["source_dir"])
    except SceneError as err:
        raise CheckpointError(f"the scene stored in {ck.path} is no longer valid: {err}") from None


def restore_simulation(ck: Checkpoint, *, device: Optional[str] = None, profile: bool = False, graph=None):
    """A :class:`Simulation` of the checkpoint's scene with its state loaded, ready for ``advance_frame()``."""
    from .simulation import Simulation

    sim = Simulation(scene_of(ck), device=device, profile=profile, graph=graph)
    try:
        sim.load_state_dict(ck.arrays)
    except ValueError as err:
        raise CheckpointError(f"checkpoint {ck.path} does not fit its scene: {err}") from None
    return sim


# ---------------------------------------------------------------------------------------------
# The state of a Simulation as named host arrays, and back


def simulation_state_dict(sim) -> dict[str, np.ndarray]:
    """Everything a later step reads, as host numpy arrays keyed ``group.name`` (a checkpoint).

    Per-particle arrays are cut at the particle count; device scalars keep their dtype, so
    :func:`load_simulation_state` restores the run bit for bit on the same device. Derived arrays
    (neighbour lists, pressure-solver scratch, computed vorticity) are not stored: every step rebuilds
    them before reading them. The arrays are the ones :class:`~solver.state.State` lists, the emitters'
    bookkeeping, the turbulence method's carried vorticity and the instant kernels.
    """
    s, n = sim.state, sim.state.count
    out: dict[str, np.ndarray] = {}
    for name in s.VEC3_FIELDS + s.FLOAT_FIELDS + ("ids",):
        out[f"state.{name}"] = getattr(s, name).numpy()[:n].copy()
    for name in s.SCALAR_FIELDS:
        out[f"state.{name}"] = getattr(s, name).numpy().copy()
    out["sim.frame_index"] = np.array(sim.frame_index, dtype=np.int64)
    out["sim.mid_step"] = np.array(int(sim.mid_step), dtype=np.int64)  # a frame's step is half done (Simulation.advance_frame)
    out["sim.count"] = np.array(n, dtype=np.int64)
    out["sim.capacity"] = np.array(s.capacity, dtype=np.int64)
    out["sim.boundary_sha256"] = np.frombuffer(sim.boundary.sha256(), dtype=np.uint8).copy()
    src = sim.sources
    out["emitter.emitted"] = np.array(src.emitted, dtype=np.int64)
    out["emitter.removed"] = np.array(src.removed, dtype=np.int64)
    out["emitter.next_id"] = np.array(src.next_id, dtype=np.int64)
    out["emitter.capacity_reached"] = np.array(src.capacity_reached, dtype=np.bool_)
    out["emitter.next_time"] = np.array([so.next_time for so in src.sources], dtype=np.float64)
    for name, arr in sim.turbulence.carried_arrays().items():
        out[f"turbulence.carried.{name}"] = arr.numpy()[:n].copy()
    for name, arr in sim.pressure.carried_arrays().items():
        out[f"pressure.{name}"] = arr.numpy()[:n].copy()
    ik = sim.turbulence.kernels
    if ik is not None:
        k = ik.count
        out["kernels.count"] = np.array(k, dtype=np.int64)
        out["kernels.generations"] = np.array(ik.generations, dtype=np.int64)
        out["kernels.centers"] = ik.sampler.samples.numpy()[:k].copy()
        out["kernels.volume"] = ik.volume.numpy()[:k].copy()
    return out


def load_simulation_state(sim, data) -> None:
    """Restore a :func:`simulation_state_dict` into ``sim`` (built from the same scene).

    Everything is checked before anything is written. Raises ValueError with a one-line message when
    the data does not fit (other capacity, boundary, emitters, vorticity scales or instant kernels).
    """

    def get(key):
        try:
            return np.asarray(data[key])
        except KeyError:
            raise ValueError(f"checkpoint lacks {key!r}") from None

    s = sim.state
    capacity, n = int(get("sim.capacity")), int(get("sim.count"))
    if capacity != s.capacity:
        raise ValueError(f"checkpoint capacity {capacity} differs from this scene's {s.capacity} particles")
    if not 0 <= n <= capacity:
        raise ValueError(f"checkpoint particle count {n} is outside 0..{capacity}")
    if get("sim.boundary_sha256").tobytes() != sim.boundary.sha256():
        raise ValueError("the boundary particles differ from the checkpoint's (a mesh file or the geometry code changed)")
    next_time = get("emitter.next_time")
    if len(next_time) != len(sim.sources.sources):
        raise ValueError(f"checkpoint has {len(next_time)} emitters, the scene {len(sim.sources.sources)}")
    carried_arrays = sim.turbulence.carried_arrays()
    scales = sorted(k.rsplit(".", 1)[1] for k in data.keys() if k.startswith("turbulence.carried."))
    if scales != sorted(carried_arrays):
        raise ValueError(f"checkpoint vorticity scales {scales} differ from the scene's {sorted(carried_arrays)}")
    ik = sim.turbulence.kernels
    if ("kernels.count" in data.keys()) != (ik is not None):
        raise ValueError("checkpoint and scene disagree on instant kernels (turbulence.large.k)")

    def per_particle(key, dtype, width):
        a = get(key)
        shape = (n, width) if width else (n,)
        if a.shape != shape or a.dtype != dtype:
            raise ValueError(f"checkpoint array {key!r} has shape {a.shape} {a.dtype}, expected {shape} {np.dtype(dtype)}")
        out = np.zeros((capacity,) + shape[1:], dtype=dtype)
        out[:n] = a
        return out

    staged = {name: per_particle(f"state.{name}", np.float32, 3) for name in s.VEC3_FIELDS}
    staged.update({name: per_particle(f"state.{name}", np.float32, 0) for name in s.FLOAT_FIELDS})
    staged["ids"] = per_particle("state.ids", np.int32, 0)
    scalars = {}
    for name in s.SCALAR_FIELDS:
        a, want = get(f"state.{name}"), getattr(s, name)
        if name == "flags" and a.shape[0] < want.shape[0]:  # a checkpoint from before the wall net's counters
            a = np.concatenate([a, np.zeros(want.shape[0] - a.shape[0], dtype=a.dtype)])
        if a.shape != tuple(want.shape) or a.dtype != want.numpy().dtype:
            raise ValueError(f"checkpoint scalar {name!r} has shape {a.shape} {a.dtype}, expected {tuple(want.shape)} {want.numpy().dtype}")
        scalars[name] = a
    carried = {name: per_particle(f"turbulence.carried.{name}", np.float32, 3) for name in carried_arrays}
    solver_arrays = sim.pressure.carried_arrays()
    solver_state = {name: per_particle(f"pressure.{name}", np.float32, 0) for name in solver_arrays}
    if ik is not None:
        k = int(get("kernels.count"))
        centers, volume = get("kernels.centers"), get("kernels.volume")
        if not 0 <= k <= ik.capacity or centers.shape != (k, 3) or volume.shape != (k,):
            raise ValueError(f"checkpoint instant kernels ({k}) do not fit this scene's capacity {ik.capacity}")

    # everything checked: write the device arrays
    for name, arr in staged.items():
        getattr(s, name).assign(arr)
    for name, arr in scalars.items():
        getattr(s, name).assign(arr)
    s.count = n
    for name, arr in carried.items():
        carried_arrays[name].assign(arr)
    for name, arr in solver_state.items():
        solver_arrays[name].assign(arr)
    src = sim.sources
    src.emitted, src.removed, src.next_id = int(get("emitter.emitted")), int(get("emitter.removed")), int(get("emitter.next_id"))
    src.capacity_reached = bool(get("emitter.capacity_reached"))
    for so, t in zip(src.sources, next_time):
        so.next_time = float(t)
    if ik is not None:
        ik.restore(k, int(get("kernels.generations")), centers, volume)
    sim.frame_index = int(get("sim.frame_index"))
    sim.mid_step = bool(int(data["sim.mid_step"])) if "sim.mid_step" in data.keys() else False  # older checkpoints: whole steps
    sim._lists_stale = sim.mid_step
    sim.health.reset_overflow()
    sim.health.reset_wall_net()
    sim.frame_wall_net = 0
