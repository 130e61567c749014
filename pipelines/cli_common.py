"""What the CLI's modules share: the installed version and one-line message text."""

from __future__ import annotations

from importlib import metadata


def version() -> str:
    try:
        return metadata.version("turbsph")
    except metadata.PackageNotFoundError:
        return "0.1.0+source"


def one_line(text: object) -> str:
    return " ".join(str(text).split())
