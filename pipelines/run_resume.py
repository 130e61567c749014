"""``turbsph run --resume RUN_DIR``: the checkpoint and scene to continue from, and the restored simulation."""

from __future__ import annotations

from pathlib import Path

from turbsph.pipelines.errors import CliError


def resume_point(args):
    """The checkpoint of ``--resume RUN_DIR`` and the scene stored in it (refusing what does not fit, in one line).

    ``--frames N`` extends the run: the stored scene's ``output.frames`` becomes N (N at least the frames done).
    """
    from turbsph.solver.checkpoint import CheckpointError, read_checkpoint, scene_of

    given = [name for name, value in (("SCENE", args.scene), ("--out", args.out), ("--set", args.overrides), ("--overwrite", args.overwrite),
                                      ("--conventional", args.conventional)) if value]
    if given:
        raise CliError(f"--resume continues a run as it was started (its checkpoint holds the scene); it takes no {', '.join(given)}")
    if args.frames is not None and args.frames < 0:
        raise CliError(f"--frames must be >= 0, got {args.frames}")
    folder = Path(args.resume)
    try:
        if not folder.is_dir():
            raise CliError(f"--resume: run folder {folder} not found" if not folder.exists() else f"--resume: {folder} is not a folder")
        ck = read_checkpoint(folder)
        scene = scene_of(ck)
    except CheckpointError as err:
        raise CliError(str(err)) from None
    except OSError as err:
        raise CliError(f"--resume: cannot read {folder}: {err.strerror or err}") from None
    if not 0 <= ck.frame_index <= scene.output.frames:
        raise CliError(f"checkpoint {ck.path} is at frame {ck.frame_index}, outside the run's 0..{scene.output.frames}")
    _check_series_before(folder, scene.name, ck.frame_index)
    overrides = list(ck.meta.get("overrides") or [])
    if args.frames is not None and args.frames != scene.output.frames:
        if args.frames < ck.frame_index:
            raise CliError(f"--resume {folder} --frames {args.frames}: the run's checkpoint is after frame {ck.frame_index}; "
                           f"--frames must be at least {ck.frame_index} (frames are never dropped on resume)")
        ck.meta["run_frames"] = scene.output.frames  # what the run was started for (restore sizes emitters from it)
        ck.meta["scene"]["output"]["frames"] = args.frames  # the stored scene, extended (or shortened to what is not yet done)
        try:
            scene = scene_of(ck)
        except CheckpointError as err:
            raise CliError(f"--frames {args.frames}: {err}") from None
        overrides = [o for o in overrides if not o.replace(" ", "").startswith("output.frames=")] + [f"output.frames={args.frames}"]
    return ck, scene, ck.meta.get("scene_file"), overrides


def restore(ck, scene, device: str, graph):
    """A Simulation of the checkpoint's scene (``ck.meta`` perhaps extended to more frames) with its state loaded.

    More frames can mean more particle slots (emitters emit for longer): the state is stored at the
    particle count, so the stored capacity is raised by what the emitters emit after the old end.
    """
    from turbsph.solver.checkpoint import Checkpoint, restore_simulation

    arrays = ck.arrays
    old_frames = int(ck.meta.get("run_frames", scene.output.frames))
    if scene.emitters and not scene.particles.capacity and scene.output.frames > old_frames:
        import numpy as np

        from turbsph.solver.emitter import emitted_by

        rate, spacing = scene.output.frame_rate, scene.particles.spacing
        more = sum(emitted_by(em, spacing, scene.output.frames / rate) - emitted_by(em, spacing, old_frames / rate) for em in scene.emitters)
        if more > 0:
            arrays = dict(arrays)
            arrays["sim.capacity"] = np.array(int(np.asarray(arrays["sim.capacity"])) + more, dtype=np.int64)
            arrays["emitter.capacity_reached"] = np.array(False)
    return restore_simulation(Checkpoint(path=ck.path, meta=ck.meta, arrays=arrays), device=device, graph=graph)


def _check_series_before(folder: Path, series_name: str, last: int) -> None:
    """The series must hold frames 0..last (the checkpoint was written after they were on disk)."""
    from turbsph.vtk_io import read_pvd
    from turbsph.vtk_io.series import frame_index_from_name

    pvd = folder / f"{series_name}.pvd"
    try:
        listed = {frame_index_from_name(series_name, e.file): e.file for e in read_pvd(pvd)} if pvd.is_file() else {}
        missing = [i for i in range(last + 1) if i not in listed or not (folder / listed[i]).is_file()]
    except (OSError, ValueError) as err:
        raise CliError(f"--resume: cannot read the series index {pvd}: {err}") from None
    if missing:
        shown = ", ".join(map(str, missing[:5])) + (", ..." if len(missing) > 5 else "")
        raise CliError(f"--resume: {pvd} lacks frame(s) {shown} before the checkpoint's frame {last}; the run folder was changed, start the run again")
