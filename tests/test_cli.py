"""The ``turbsph run`` command line, run in subprocesses as a user runs it.

Checks exit codes (see ``pipelines/cli.py``), the one-line ``turbsph: error:``
messages (never a traceback), and the files of a run. A hypothesis fuzz feeds
mutated copies of ``sample_scenes/quick.toml`` to ``turbsph.solver.scene.load_scene``
(in-process) and a few of them to the CLI.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
import xml.etree.ElementTree as ElementTree
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

REPO = Path(__file__).resolve().parents[1]
QUICK = REPO / "sample_scenes" / "quick.toml"
QUICK_TEXT = QUICK.read_text(encoding="utf-8")

EXIT_OK, EXIT_INTERNAL, EXIT_BAD_INPUT, EXIT_UNSTABLE = 0, 1, 2, 3

# settings that make the quick dam break blow up within a few frames: WCSPH with
# a 1 m/s sound speed (the falling water soon outruns it) and steps up to 50 ms;
# the walls stop holding the water in frame 2 (the wall net's count; at 0.5 m/s in frame 1,
# before any progress line)
UNSTABLE_SETTINGS = (
    "--set", 'solver.method="wcsph"',
    "--set", "solver.cfl=1.0",
    "--set", "solver.wcsph.speed_of_sound=1.0",
    "--set", "solver.max_dt=0.05",
)

HAS_GPU = shutil.which("nvidia-smi") is not None or any(Path("/dev").glob("nvidia[0-9]*"))


def cli_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.pop("TURBSPH_DEBUG", None)
    return env


def run_cli(*args: str | os.PathLike, timeout: float = 180) -> subprocess.CompletedProcess:
    """``python -m turbsph.pipelines.cli ARGS`` from the repository root, as a user would run it."""
    return subprocess.run(
        [sys.executable, "-m", "turbsph.pipelines.cli", *map(str, args)],
        cwd=REPO, env=cli_env(), stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout,
    )


def error_lines(proc: subprocess.CompletedProcess) -> list[str]:
    return [line for line in proc.stderr.splitlines() if line.startswith("turbsph: error:")]


def assert_bad_input(proc: subprocess.CompletedProcess, *needles: str, code: int = EXIT_BAD_INPUT) -> str:
    """Exit ``code``; stderr is exactly one ``turbsph: error:`` line holding every needle; no traceback."""
    report = f"rc={proc.returncode}\nstdout:\n{proc.stdout[-3000:]}\nstderr:\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, report
    assert proc.returncode == code, report
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, report
    line = lines[0]
    assert line.startswith("turbsph: error: "), report
    for needle in needles:
        assert needle in line, f"{needle!r} not in the message\n{report}"
    assert proc.stdout == "", report
    return line


def scene_with(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def set_key(text: str, table: str, key: str, value: str | None) -> str:
    """Rewrite ``key = ...`` in ``[table]`` / ``[[table]]`` ("" for the top level); None deletes the line.

    Works on the text, whatever the value in quick.toml is today.
    """
    headers = [m for m in re.finditer(r"^\[\[?([^\]]+)\]\]?[ \t]*$", text, flags=re.M)]
    starts = [0] + [m.end() for m in headers]
    names = [""] + [m.group(1).strip() for m in headers]
    ends = [m.start() for m in headers] + [len(text)]
    section = names.index(table)  # the first such table
    body = text[starts[section]:ends[section]]
    pattern = re.compile(rf"^{re.escape(key)}[ \t]*=.*\n?", flags=re.M)
    assert len(pattern.findall(body)) == 1, f"quick.toml changed: no single {key!r} in [{table}]"
    body = pattern.sub("" if value is None else f"{key} = {value}\n", body)
    return text[:starts[section]] + body + text[ends[section]:]


def pvd_entries(pvd: Path) -> list[tuple[float, str]]:
    """(time, file) of every DataSet of a .pvd, parsed here independently of vtk_io."""
    root = ElementTree.parse(pvd).getroot()
    return [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]


# --------------------------------------------------------------------------- a good run


@pytest.fixture(scope="module")
def good_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "run"
    proc = run_cli("run", QUICK, "--out", out, "--frames", "3", "--device", "cpu")
    return proc, out


def test_good_run_exits_0_and_writes_the_series(good_run):
    proc, out = good_run
    assert proc.returncode == EXIT_OK, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    assert not error_lines(proc)
    assert proc.stdout == "", "nothing but the series goes to stdout (no Warp banner)"
    entries = pvd_entries(out / "quick.pvd")
    assert [f for _, f in entries] == [f"quick_{i:06d}.vtu" for i in range(4)]
    assert np.allclose([t for t, _ in entries], [0.0, 0.04, 0.08, 0.12], rtol=0, atol=1e-12)
    assert sorted(p.name for p in out.glob("*.vtu")) == [f"quick_{i:06d}.vtu" for i in range(4)]
    for name in [f for _, f in entries]:
        assert (out / name).stat().st_size > 0

    rows = (out / "timings.csv").read_text().strip().splitlines()
    assert rows[0].split(",") == ["frame", "time", "steps", "wall_seconds", "particles", "pressure_iterations"]
    assert len(rows) == 4, rows  # header + frames 1..3
    for k, row in enumerate(rows[1:], start=1):
        frame, t, steps, wall, particles, iterations = row.split(",")
        assert int(frame) == k and math.isclose(float(t), 0.04 * k, abs_tol=1e-9)
        assert int(steps) > 0 and float(wall) >= 0 and int(particles) > 0 and int(iterations) >= 0

    record = json.loads((out / "run.json").read_text())
    assert record["exit_code"] == 0
    assert record["device"] == "cpu"
    assert record["fluid_particles"] == int(rows[1].split(",")[4]) > 0
    assert record["frames_done"] == 3
    assert record["scene"]["name"] == "quick" and record["scene"]["output"]["frames"] == 3
    assert not list(out.glob(".*tmp")), "no temporary files are left behind"


def test_step_loop_graph_writes_the_frames_of_the_host_loop(good_run, tmp_path):
    """``--step-loop graph`` (CPU: the frame as one captured graph) writes bitwise the default host loop's frames."""
    import pyvista as pv

    _, host_out = good_run
    out = tmp_path / "graph"
    proc = run_cli("run", QUICK, "--out", out, "--frames", "3", "--device", "cpu", "--step-loop", "graph", "--quiet")
    assert proc.returncode == EXIT_OK, proc.stderr[-3000:]
    assert json.loads((out / "run.json").read_text())["step_loop"] == "graph"
    assert json.loads((host_out / "run.json").read_text())["step_loop"].startswith("host")
    for i in range(4):
        a, b = pv.read(out / f"quick_{i:06d}.vtu"), pv.read(host_out / f"quick_{i:06d}.vtu")
        assert np.array_equal(a.points, b.points)
        assert np.array_equal(a.point_data["velocity"], b.point_data["velocity"])


def test_good_run_reports_progress_on_stderr(good_run):
    proc, _ = good_run
    progress = [line for line in proc.stderr.splitlines() if line.startswith("frame ")]
    assert [line.split()[1] for line in progress] == ["1/3", "2/3", "3/3"], proc.stderr
    for line in progress:
        for word in ("particles", "steps/s", "ETA"):
            assert word in line, line
    assert "Warp CUDA warning" not in proc.stderr  # the CLI reports devices itself


def test_version():
    proc = run_cli("--version")
    assert proc.returncode == 0, proc.stderr
    assert re.fullmatch(r"turbsph \S+\n", proc.stdout), proc.stdout
    assert "Traceback" not in proc.stderr


def test_no_command_prints_help():
    proc = run_cli()
    assert proc.returncode == 0, proc.stderr
    assert "run" in proc.stdout and "Traceback" not in proc.stderr


def test_run_without_a_scene_is_refused():
    assert_bad_input(run_cli("run"), "scene")


def test_unknown_option_is_refused(tmp_path):
    assert_bad_input(run_cli("run", QUICK, "--out", tmp_path / "o", "--fast"), "--fast")


# --------------------------------------------------------------------------- bad scenes

MESH_OBSTACLE = '\n[[obstacles]]\nshape = "mesh"\nfile = "nope.obj"\n'

BAD_SCENES = {
    "unknown key": (lambda t: set_key(t, "solver", "method", None).replace("[solver]\n", '[solver]\nmetod = "wcsph"\n', 1), ["solver.metod", "unknown key"]),
    "wrong type": (lambda t: set_key(t, "particles", "spacing", '"small"'), ["particles.spacing", "expected a number"]),
    "negative spacing": (lambda t: set_key(t, "particles", "spacing", "-0.04"), ["particles.spacing", "positive"]),
    "zero spacing": (lambda t: set_key(t, "particles", "spacing", "0"), ["particles.spacing"]),
    "block outside domain": (lambda t: set_key(t, "fluid_blocks", "hi", "[0.28, 0.4, 9.0]"), ["fluid_blocks.0", "outside the domain"]),
    "missing mesh file": (lambda t: t + MESH_OBSTACLE, ["obstacles.0.file", "nope.obj"]),
    "unknown solver": (lambda t: set_key(t, "solver", "method", '"sph"'), ["solver.method", "'wcsph'", "'pcisph'"]),
    "invalid TOML": (lambda t: t + "\nfluid_blocks = [1, 2\n", ["not valid TOML"]),
    "duplicate key": (lambda t: 'name = "again"\n' + t, ["not valid TOML"]),
    "no fluid": (lambda t: set_key(set_key(t, "fluid_blocks", "lo", None), "fluid_blocks", "hi", None).replace("[[fluid_blocks]]\n", ""), ["fluid_blocks"]),
    "missing required key": (lambda t: set_key(t, "particles", "spacing", None), ["particles.spacing", "missing"]),
    "bad vector": (lambda t: set_key(t, "domain", "lo", "[0.0, 0.0]"), ["domain.lo", "3 numbers"]),
    "name with a slash": (lambda t: set_key(t, "", "name", '"a/b"'), ["name"]),
}


@pytest.mark.parametrize("case", list(BAD_SCENES), ids=list(BAD_SCENES))
def test_bad_scene_is_refused_with_one_line(tmp_path, case):
    mutate, needles = BAD_SCENES[case]
    scene = scene_with(tmp_path, mutate(QUICK_TEXT))
    out = tmp_path / "out"
    assert_bad_input(run_cli("run", scene, "--out", out, "--frames", "1", "--device", "cpu"), *needles)
    assert not out.exists(), "nothing is created for a bad scene"


def test_scene_file_that_is_not_utf8(tmp_path):
    scene = tmp_path / "latin1.toml"
    scene.write_bytes(("# Dammbruch f\xfcr die Tests\n" + QUICK_TEXT).encode("latin-1", "replace"))
    assert_bad_input(run_cli("run", scene, "--out", tmp_path / "o", "--device", "cpu"), "latin1.toml")


def test_missing_scene_file(tmp_path):
    missing = tmp_path / "no_such_scene.toml"
    assert_bad_input(run_cli("run", missing, "--out", tmp_path / "o", "--device", "cpu"), "no_such_scene.toml", "not found")


def test_scene_path_is_a_folder(tmp_path):
    assert_bad_input(run_cli("run", tmp_path, "--out", tmp_path / "o", "--device", "cpu"), str(tmp_path))


@pytest.mark.parametrize(
    "override, needles",
    [
        ("solver.foo=1", ["solver.foo", "unknown key"]),
        ("particles.spacing=-1", ["particles.spacing", "positive"]),
        ("particles.spacing=abc", ["particles.spacing", "expected a number"]),
        ("nonsense", ["--set", "key.path=value"]),
        ("fluid_blocks.5.lo=[0, 0, 0]", ["fluid_blocks.5", "out of range"]),
        ("name.x=1", ["name", "not a table"]),
        ("solver.pcisph.min_iterations=2.5", ["solver.pcisph.min_iterations", "integer"]),
        ('name=".."', ["'..'"]),  # valid for the scene schema, impossible as a file name
        ("turbulence.small.filter_radius_factor=2.5", ["turbulence.small.filter", "filter_radius_factor <= 2"]),  # three_pass walks the H lists
        ("solver.wcsph.density_diffusion=2", ["solver.wcsph.density_diffusion", "must be in [0, 1]"]),  # without the range check: a run
    ],
)
def test_bad_override_is_refused(tmp_path, override, needles):
    proc = run_cli("run", QUICK, "--out", tmp_path / "o", "--frames", "1", "--device", "cpu", "--set", override)
    assert_bad_input(proc, *needles)


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file.txt"
    blocker.write_text("a regular file, so nothing can be created below it (works as root too)")
    out = blocker / "sub"
    assert_bad_input(run_cli("run", QUICK, "--out", out, "--frames", "1", "--device", "cpu"), str(out), "not writable")
    assert blocker.read_text().startswith("a regular file")


def test_output_path_is_a_file(tmp_path):
    out = tmp_path / "file.txt"
    out.write_text("x")
    assert_bad_input(run_cli("run", QUICK, "--out", out, "--frames", "1", "--device", "cpu"), str(out), "not a folder")


def _snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.iterdir())}


def test_existing_series_needs_overwrite(tmp_path):
    out = tmp_path / "run"
    first = run_cli("run", QUICK, "--out", out, "--frames", "2", "--device", "cpu", "--quiet")
    assert first.returncode == 0, first.stderr[-3000:]
    before = _snapshot(out)
    assert {"quick.pvd", "quick_000002.vtu", "timings.csv", "run.json"} <= set(before)

    again = run_cli("run", QUICK, "--out", out, "--frames", "1", "--device", "cpu")
    assert_bad_input(again, "already holds a series", "--overwrite", str(out))
    assert _snapshot(out) == before, "a refused run leaves the first run's files untouched"

    replaced = run_cli("run", QUICK, "--out", out, "--frames", "1", "--device", "cpu", "--overwrite", "--quiet")
    assert replaced.returncode == 0, replaced.stderr[-3000:]
    assert [f for _, f in pvd_entries(out / "quick.pvd")] == ["quick_000000.vtu", "quick_000001.vtu"]
    assert sorted(p.name for p in out.glob("*.vtu")) == ["quick_000000.vtu", "quick_000001.vtu"]
    assert json.loads((out / "run.json").read_text())["scene"]["output"]["frames"] == 1


@pytest.mark.parametrize("frames, needles", [("-1", ["--frames", "-1"]), ("abc", ["--frames", "abc"])])
def test_bad_frame_count(tmp_path, frames, needles):
    out = tmp_path / "o"
    assert_bad_input(run_cli("run", QUICK, "--out", out, "--frames", frames, "--device", "cpu"), *needles)
    assert not out.exists()


def test_unknown_device(tmp_path):
    assert_bad_input(run_cli("run", QUICK, "--out", tmp_path / "o", "--device", "tpu"), "--device", "tpu")


@pytest.mark.skipif(HAS_GPU, reason="this machine has an NVIDIA GPU")
def test_cuda_without_a_gpu(tmp_path):
    out = tmp_path / "o"
    assert_bad_input(run_cli("run", QUICK, "--out", out, "--frames", "1", "--device", "cuda"), "--device cuda", "no CUDA device", "--device cpu")
    assert not out.exists(), "the device is checked before the output folder is made"


def test_absurd_spacing_gives_one_line_not_a_traceback(tmp_path):
    # a subnormal spacing passes the scene's "positive" check; whatever fails later must fail in one line
    proc = run_cli("run", QUICK, "--out", tmp_path / "o", "--frames", "1", "--device", "cpu", "--set", "particles.spacing=1e-320")
    assert "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert proc.returncode in (EXIT_INTERNAL, EXIT_BAD_INPUT), proc.stderr[-3000:]
    assert len(error_lines(proc)) == 1 and proc.stderr.strip().splitlines()[-1].startswith("turbsph: error:"), proc.stderr


# --------------------------------------------------------------------------- an unstable run


def test_unstable_run_exits_3_and_keeps_the_good_frames(tmp_path):
    from turbsph.vtk_io import read_series

    out = tmp_path / "blowup"
    proc = run_cli("run", QUICK, "--out", out, "--frames", "12", "--device", "cpu", *UNSTABLE_SETTINGS)
    report = f"rc={proc.returncode}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, report
    assert proc.returncode == EXIT_UNSTABLE, report
    errors = error_lines(proc)
    assert len(errors) == 1 and proc.stderr.strip().splitlines()[-1] == errors[0], report
    assert "unstable" in errors[0], report
    for line in proc.stderr.strip().splitlines():  # nothing but the header, disk estimate, progress, warnings and the error
        assert line.startswith(("turbsph ", "turbsph: frame 1 is ", "frame ", "turbsph: warning: ", "turbsph: error: ")), report

    entries = pvd_entries(out / "quick.pvd")
    kept = len(entries)
    assert 1 <= kept <= 12, report
    assert f"frames 0..{kept - 1} are kept" in errors[0], report
    assert [f for _, f in entries] == [f"quick_{i:06d}.vtu" for i in range(kept)]
    assert np.allclose([t for t, _ in entries], [0.04 * i for i in range(kept)], atol=1e-12)
    assert not list(out.glob(".*tmp")), "no half-written frame is left behind"

    series = read_series(out / "quick.pvd")
    assert len(series) == kept
    for i in range(kept):
        arrays = series.arrays(i)
        for name in ("points", "velocity", "speed", "density", "pressure"):
            assert np.isfinite(arrays[name]).all(), f"frame {i}: {name} is not finite"
    record = json.loads((out / "run.json").read_text())
    assert record["exit_code"] == EXIT_UNSTABLE and record["frames_done"] == kept - 1
    assert len((out / "timings.csv").read_text().strip().splitlines()) == kept  # header + frames 1..kept-1


def test_tty_progress_line_is_ended_before_the_error(tmp_path):
    """On a terminal the progress line is rewritten in place; the error must still start a line."""
    import pty
    import select

    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "turbsph.pipelines.cli", "run", str(QUICK), "--out", str(tmp_path / "tty"), "--frames", "12", "--device", "cpu", *UNSTABLE_SETTINGS],
        cwd=REPO, env=cli_env(), stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave,
    )
    os.close(slave)
    chunks, deadline = [], time.monotonic() + 120
    try:
        while time.monotonic() < deadline:
            readable, _, _ = select.select([master], [], [], 1.0)
            if not readable:
                if proc.poll() is not None:
                    break
                continue
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
        rc = proc.wait(timeout=60)
    text = b"".join(chunks).decode("utf-8", "replace").replace("\r\n", "\n")
    assert rc == EXIT_UNSTABLE, text[-3000:]
    assert "\rframe 1/12" in text, "progress is rewritten in place on a terminal"
    lines = text.split("\n")
    assert any(line.startswith("turbsph: error: simulation unstable") for line in lines), text[-3000:]
    assert "Traceback" not in text


def test_interrupt_exits_130_and_keeps_the_frames(tmp_path):
    import signal

    out = tmp_path / "interrupted"
    proc = subprocess.Popen(
        [sys.executable, "-m", "turbsph.pipelines.cli", "run", str(QUICK), "--out", str(out), "--frames", "500", "--device", "cpu"],
        cwd=REPO, env=cli_env(), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    seen = []
    try:
        for line in proc.stderr:  # wait for the first progress line, then press Ctrl-C
            seen.append(line)
            if line.startswith("frame 1/"):
                break
        proc.send_signal(signal.SIGINT)
        rest_out, rest_err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stderr = "".join(seen) + rest_err
    assert proc.returncode == 130, stderr[-3000:]
    assert "Traceback" not in stderr, stderr[-3000:]
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("turbsph: stopped by SIGINT: frames 0..") and f"'turbsph run --resume {out}' continues it" in last, stderr[-3000:]
    entries = pvd_entries(out / "quick.pvd")
    assert len(entries) >= 2 and [f for _, f in entries] == [f"quick_{i:06d}.vtu" for i in range(len(entries))]
    assert all((out / f).is_file() for _, f in entries)
    record = json.loads((out / "run.json").read_text())
    assert record["exit_code"] == 130 and record["frames_done"] == len(entries) - 1


# --------------------------------------------------------------------------- fuzzing the scene loader

BASE = tomllib.loads(QUICK_TEXT)


def toml_string(text: str) -> str:
    out = ['"']
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{toml_string(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(type(value))


def toml_document(data: dict) -> str:
    return "".join(f"{toml_string(k)} = {toml_value(v)}\n" for k, v in data.items())


def all_paths(node, prefix=()):
    """Every (path) to a value below ``node``: table keys and list positions."""
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in items:
        yield prefix + (key,)
        yield from all_paths(child, prefix + (key,))


def table_paths(node, prefix=()):
    if isinstance(node, dict):
        yield prefix
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in items:
        yield from table_paths(child, prefix + (key,))


def get_parent(data, path):
    node = data
    for key in path[:-1]:
        node = node[key]
    return node


text_st = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
key_st = st.one_of(st.sampled_from(["lo", "hi", "spacing", "method", "frames", "file", "shape", "periodic", "x", ""]), text_st)
scalar_st = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),  # TOML integers are 64-bit
    st.floats(allow_nan=True, allow_infinity=True),
    text_st,
    st.sampled_from(["wcsph", "pcisph", "mesh", "box", "sphere", "x", "z", "lz4", "speed", "nope.obj"]),
)
value_st = st.recursive(
    scalar_st,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(key_st, inner, max_size=3)),
    max_leaves=6,
)


@st.composite
def mutated_scene(draw) -> dict:
    data = json.loads(json.dumps(BASE))  # deep copy
    for _ in range(draw(st.integers(1, 3))):
        op = draw(st.sampled_from(["delete", "replace", "insert", "string"]))
        paths = sorted(all_paths(data), key=len, reverse=True)  # leaves first: hypothesis favours early choices
        if op == "insert" or not paths:
            table = draw(st.sampled_from(list(table_paths(data))))
            node = data
            for key in table:
                node = node[key]
            node[draw(key_st)] = draw(value_st)
            continue
        path = draw(st.sampled_from(paths))
        parent = get_parent(data, path)
        if op == "delete":
            del parent[path[-1]]
        elif op == "replace":
            parent[path[-1]] = draw(value_st)
        else:
            parent[path[-1]] = draw(text_st)
    return data


@st.composite
def mangled_text(draw) -> str:
    """Raw text edits: insert random text, or cut a slice out, at a random place."""
    text = QUICK_TEXT
    for _ in range(draw(st.integers(1, 2))):
        at = draw(st.integers(0, len(text)))
        if draw(st.booleans()):
            text = text[:at] + draw(st.text(max_size=10)) + text[at:]
        else:
            text = text[:at] + text[at + draw(st.integers(1, 20)):]
    return text


@pytest.fixture(scope="module")
def fuzz_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _load_or_scene_error(path: Path):
    from turbsph.solver.scene import Scene, SceneError, load_scene

    try:
        scene = load_scene(path)
    except SceneError as err:
        message = str(err)
        assert message and "\n" not in message, repr(message)
        return err
    assert isinstance(scene, Scene)
    return scene


FUZZ = settings(max_examples=40, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])


@FUZZ
@given(data=mutated_scene())
def test_fuzz_mutated_scene_loads_or_raises_scene_error(fuzz_dir, data):
    text = toml_document(data)
    assert repr(tomllib.loads(text)) == repr(data), "the test's TOML writer must round-trip"
    path = fuzz_dir / "mutated.toml"
    path.write_text(text, encoding="utf-8")
    _load_or_scene_error(path)


@FUZZ
@given(text=mangled_text())
def test_fuzz_mangled_text_loads_or_raises_scene_error(fuzz_dir, text):
    path = fuzz_dir / "mangled.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    _load_or_scene_error(path)


# type changes, deletions and junk keys only: no numeric change that could make a huge, slow scene
cli_mutation_st = st.one_of(
    st.tuples(st.just("delete"), st.sampled_from([p for p in all_paths(BASE)])),
    st.tuples(st.just("retype"), st.sampled_from([p for p in all_paths(BASE)]), st.one_of(text_st, st.booleans(), st.just([]), st.just({}))),
    st.tuples(st.just("insert"), st.sampled_from(list(table_paths(BASE))), key_st, text_st),
)


@settings(max_examples=6, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(mutation=cli_mutation_st)
def test_fuzz_cli_never_prints_a_traceback(fuzz_dir, mutation):
    data = json.loads(json.dumps(BASE))
    if mutation[0] == "insert":
        _, table, key, value = mutation
        node = data
        for k in table:
            node = node[k]
        node[key] = value
    else:
        parent = get_parent(data, mutation[1])
        if mutation[0] == "delete":
            del parent[mutation[1][-1]]
        else:
            parent[mutation[1][-1]] = mutation[2]
    scene = fuzz_dir / "cli.toml"
    scene.write_text(toml_document(data), encoding="utf-8")
    out = Path(tempfile.mkdtemp(dir=fuzz_dir))
    proc = run_cli("run", scene, "--out", out, "--frames", "0", "--device", "cpu", "--overwrite", "--quiet", timeout=120)
    report = f"{mutation!r}\nrc={proc.returncode}\n{proc.stderr[-3000:]}"
    assert "Traceback" not in proc.stderr, report
    if proc.returncode == EXIT_OK:
        assert not error_lines(proc), report
    else:
        assert proc.returncode == EXIT_BAD_INPUT, report
        assert len(proc.stderr.strip().splitlines()) == 1 and error_lines(proc), report


# --------------------------------------------------------------------------- loader bugs found by fuzzing

def test_scene_loader_huge_integer_for_a_number(tmp_path):
    from turbsph.solver.scene import SceneError, load_scene

    scene = scene_with(tmp_path, set_key(QUICK_TEXT, "particles", "spacing", "1" + "0" * 400))
    with pytest.raises(SceneError):
        load_scene(scene)


def test_scene_loader_overlong_mesh_file_name(tmp_path):
    from turbsph.solver.scene import SceneError, load_scene

    scene = scene_with(tmp_path, QUICK_TEXT + MESH_OBSTACLE.replace("nope.obj", "a" * 5000 + ".obj"))
    with pytest.raises(SceneError):
        load_scene(scene)


def test_scene_loader_subnormal_spacing_with_periodic_axis(tmp_path):
    from turbsph.solver.scene import SceneError, load_scene

    text = set_key(QUICK_TEXT, "particles", "spacing", "1e-320")
    text = text.replace("[domain]\n", '[domain]\nperiodic = ["z"]\n', 1)
    with pytest.raises(SceneError):
        load_scene(scene_with(tmp_path, text))


def test_cli_reports_loader_failures_in_one_line(tmp_path):
    """Whatever the loader raises, the CLI gives one line and exit 2 (the three cases above)."""
    big = scene_with(tmp_path, set_key(QUICK_TEXT, "particles", "spacing", "1" + "0" * 400), "big.toml")
    assert_bad_input(run_cli("run", big, "--out", tmp_path / "o1", "--device", "cpu"), "big.toml")
    long_mesh = scene_with(tmp_path, QUICK_TEXT + MESH_OBSTACLE.replace("nope.obj", "a" * 5000 + ".obj"), "long.toml")
    assert_bad_input(run_cli("run", long_mesh, "--out", tmp_path / "o2", "--device", "cpu"), "long.toml")


def test_a_second_run_into_a_folder_in_use_is_refused(tmp_path):
    import fcntl

    out = tmp_path / "busy"
    out.mkdir()
    with open(out / ".turbsph.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another run holds the folder
        proc = run_cli("run", QUICK, "--out", out, "--frames", "1", "--device", "cpu")
    assert proc.returncode == EXIT_BAD_INPUT
    assert "in use by another turbsph run" in proc.stderr and "Traceback" not in proc.stderr
    assert not list(out.glob("*.vtu"))


def test_a_scene_too_large_for_the_memory_is_refused_before_allocation(tmp_path):
    started = time.perf_counter()
    proc = run_cli("run", REPO / "sample_scenes" / "dam_break.toml", "--out", tmp_path / "big", "--frames", "1", "--device", "cpu", "--set", "particles.spacing=0.0005")
    assert_bad_input(proc, "GiB", "particles.spacing")
    assert time.perf_counter() - started < 60  # refused up front, not after building 10^9 particles
