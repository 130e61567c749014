"""CPU frames are bitwise the recorded ones: the guard of every change that must not move the numbers.

``tests/data/frame_hashes.json`` holds the SHA-256 of every frame array (positions and each point
field) of a few short runs at reduced resolution, recorded on the CPU (``python tests/test_frames_bitwise.py
--record`` rewrites it; do that only for a change that is meant to change the physics, and say so in the
commit). The conventional cases date from before the architecture rebuild; the method cases were
re-recorded when the normal and large scales got the kernel-gradient correction. A refactor that reorders a
sum, changes a constant or drops a pass changes a hash.

Broken on purpose to see it fail: the dam break's viscosity 1.0e-5 -> 1.0001e-5 (the three dam-break
cases failed at frame 1, the stream passed), and the Eq. 6 strength ``k epsilon`` scaled by 1.0001
(both method cases failed at frame 1, the conventional ones passed).
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

from devices import DEVICE  # noqa: E402
from turbsph.solver.scene import load_scene  # noqa: E402
from turbsph.solver.simulation import Simulation  # noqa: E402
from paths import SCENES  # noqa: E402

RECORD = HERE / "data" / "frame_hashes.json"

CONVENTIONAL = ["turbulence.hermite=false", "turbulence.large.k=0", "turbulence.normal.k=0", "turbulence.small.k=0"]

#: name -> (scene file, overrides, frames)
CASES = {
    "dam_break_method": ("dam_break.toml", ["particles.spacing=0.04"], 3),
    "dam_break_conventional": ("dam_break.toml", ["particles.spacing=0.04", *CONVENTIONAL], 3),
    "dam_break_wcsph": ("dam_break.toml", ["particles.spacing=0.04", "solver.method=wcsph", *CONVENTIONAL], 3),
    "stream_method": ("stream.toml", ["particles.spacing=0.025"], 4),
}


def frame_digests(frame) -> dict[str, str]:
    """SHA-256 of the positions and of every point field of one frame (bytes as stored)."""
    out = {"positions": hashlib.sha256(np.ascontiguousarray(frame.positions).tobytes()).hexdigest()}
    for name in sorted(frame.point_data):
        out[name] = hashlib.sha256(np.ascontiguousarray(frame.point_data[name]).tobytes()).hexdigest()
    return out


def run_case(name: str) -> list[dict[str, str]]:
    """Frame digests of one case, frames 0..frames (frame 0 is the initial state)."""
    scene_file, overrides, frames = CASES[name]
    sim = Simulation(load_scene(SCENES / scene_file, overrides), device="cpu")
    out = [frame_digests(sim.frame())]
    for _ in range(frames):
        sim.advance_frame()
        out.append(frame_digests(sim.frame()))
    return out


@pytest.mark.skipif(DEVICE != "cpu", reason="bitwise equality holds on the CPU only (CUDA float atomics sum in any order)")
@pytest.mark.parametrize("name", sorted(CASES))
def test_frames_are_bitwise_the_recorded_ones(name):
    recorded = json.loads(RECORD.read_text())[name]
    got = run_case(name)
    assert len(got) == len(recorded)
    for index, (want, have) in enumerate(zip(recorded, got)):
        differing = sorted(k for k in set(want) | set(have) if want.get(k) != have.get(k))
        assert not differing, f"{name}: frame {index} differs in {differing}"


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/test_frames_bitwise.py --record")
    RECORD.parent.mkdir(exist_ok=True)
    RECORD.write_text(json.dumps({name: run_case(name) for name in sorted(CASES)}, indent=1) + "\n")
    print(f"wrote {RECORD}")
