"""What the CLI's modules share: the installed version and one-line message text."""

from __future__ import annotations

from importlib import metadata


def version() -> str:
    """The installed turbsph version (``0.1.0+source`` in a tree that is not installed)."""
    try:
        return metadata.version("turbsph")
    except metadata.PackageNotFoundError:
        return "0.1.0+source"


def one_line(text: object) -> str:
    """``text`` with its white space (newlines included) folded to single spaces."""
    return " ".join(str(text).split())
