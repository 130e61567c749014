"""Paths of the repository the tests run in (the sample scenes the tests read are the repository's own)."""

from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "sample_scenes"
