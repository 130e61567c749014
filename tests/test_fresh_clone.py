"""A clone anywhere: the committed repository, cloned into a folder with no ``../shared`` beside it,
installed (not editable) into a fresh virtual environment outside the source tree, and used from
another working directory: a scene, the accuracy benchmark, a figure and an analysis all succeed,
and the code that runs is the installed ``turbsph.*`` package, not the clone's folders.

Slow (a real ``pip install`` with its dependencies, from the package cache where it has them):
marked ``slow``; it runs in CI and with ``python -m pytest`` (``-m "not slow"`` skips it).
Broken on purpose: the validation data left out of the package data (failed: the installed
package could not read dam_break_surge_front.csv).

Made cheaper (same checks): the virtual environment is created ``--without-pip`` and this test's own
pip installs into it (``pip --python ENV/bin/python install``: the same files land in the same fresh
environment, without bootstrapping a second pip there first), with ``--no-compile`` (no byte-compiling of
the ~1 GB of dependencies; Python compiles what it imports). About 15-25 s less of a ~100 s test.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from paths import REPO

pytestmark = pytest.mark.slow


def _run(cmd, cwd, env, timeout=900):
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} exited {proc.returncode}:\n{proc.stdout[-1500:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.mark.skipif(shutil.which("git") is None or not (REPO / ".git").exists(), reason="needs git and a git checkout")
def test_a_fresh_clone_installs_and_runs_from_anywhere(tmp_path):
    clone = tmp_path / "somewhere" / "turbsph"
    subprocess.run(["git", "clone", "--quiet", str(REPO), str(clone)], check=True, timeout=300)
    assert not (clone.parent.parent / "shared").exists() and not (clone.parent / "shared").exists()
    venv = tmp_path / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=300)
    bin_dir = venv / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "TURBSPH_VALIDATION_DIR")}
    env["PATH"] = f"{bin_dir}{os.pathsep}{env.get('PATH', '')}"
    env["PYTHONNOUSERSITE"] = "1"
    _run([sys.executable, "-m", "pip", "--python", bin_dir / "python", "install", "-q", "--no-compile", str(clone)], cwd=tmp_path, env=env,
         timeout=1500)
    work = tmp_path / "work"
    work.mkdir()
    where = _run([bin_dir / "python", "-c", "import turbsph.solver, turbsph.pipelines; print(turbsph.solver.__file__)"], cwd=work, env=env)
    assert str(venv) in where.stdout and str(clone) not in where.stdout
    # the reference data the accuracy cases read travel with the installed package
    _run([bin_dir / "python", "-c", "from turbsph.pipelines.validation import load_surge_front, load_tgv3d_reference; "
          "assert load_surge_front() and len(load_tgv3d_reference()) > 10; "
          "from turbsph.pipelines.bench.spheric import load_reference; assert len(load_reference()['times']) > 100"], cwd=work, env=env)
    turbsph = bin_dir / "turbsph"
    _run([turbsph, "run", clone / "sample_scenes" / "quick.toml", "--frames", "4", "--out", "quick", "--device", "cpu", "--quiet"], cwd=work, env=env)
    assert (work / "quick" / "quick.pvd").exists() and (work / "quick" / "run.json").exists()
    bench = _run([turbsph, "bench", "accuracy", "--quick", "--cases", "hydrostatic,poiseuille", "--out", "acc"], cwd=work, env=env, timeout=1500)
    assert (work / "acc" / "accuracy.json").exists(), bench.stdout[-1000:]
    _run([turbsph, "run", clone / "sample_scenes" / "quick.toml", "--frames", "4", "--out", "quick_conventional", "--device", "cpu", "--quiet",
          "--conventional"], cwd=work, env=env)
    _run([turbsph, "figure", "figure3", "quick_conventional", "quick", "--out", "figure3.png"], cwd=work, env=env)
    assert (work / "figure3.png").stat().st_size > 10_000
    _run([turbsph, "analyze", "quick", "--out", "analysis"], cwd=work, env=env)
    assert any((work / "analysis").glob("*.csv"))
