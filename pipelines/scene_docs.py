"""Write docs/scene_format.md from the scene dataclasses (one source of truth for keys, units, defaults).

    python -m turbsph.pipelines.scene_docs > docs/scene_format.md
"""

from turbsph.solver.scene import Scene, document_dataclass

HEADER = """# Scene format

Scenes are TOML files, SI units, y up. This page is generated from `solver/scene.py`
(`python -m turbsph.pipelines.scene_docs > docs/scene_format.md`); the loader refuses unknown keys,
wrong types and out-of-range values with a one-line message naming the key.
Arrays of tables are written `[[fluid_blocks]]` / `[[obstacles]]`; their keys are shown as `fluid_blocks[].lo`.
Any key can be overridden from the command line: `--set solver.cfl=0.3`, `--set obstacles.0.radius=0.1`.

| key | type | default | meaning |
|---|---|---|---|
"""


def render() -> str:
    rows = document_dataclass(Scene)
    lines = [f"| `{k}` | {t} | `{d}` | {doc} |" for k, t, d, doc in rows]
    return HEADER + "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(render(), end="")
