"""Laying rendered panels out as one matplotlib figure, and what every figure shares (frames, colour ranges, titles)."""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from turbsph.vtk_io import Series

from .analysis import PipelineError
from .rendering import Panel

PAPER_FRAMES = {
    "figure3": (455, 622),
    "figure4": (77, 103),
    "figure5": (87, 117, 147, 177),
    "figure7": (50, 100, 150),
    "figure8": (50, 100, 150),
}


@dataclass
class FigureResult:
    """A composed figure and the panels it is made of.

    Attributes
    ----------
    figure : matplotlib.figure.Figure
    panels : list of list of Panel
        ``panels[row][column]``.
    axes : list of list of matplotlib Axes
        The image axes, same shape.
    """

    figure: object
    panels: list[list[Panel]]
    axes: list[list[object]]
    name: str = ""

    def figure_pixel(self, row: int, column: int, xy: np.ndarray) -> np.ndarray:
        """Panel pixel coordinates (column, row) to pixel coordinates of the saved PNG (at the figure's dpi)."""
        axes = self.axes[row][column]
        height = self.figure.get_size_inches()[1] * self.figure.dpi
        display = axes.transData.transform(np.asarray(xy, dtype=np.float64).reshape(-1, 2) - 0.5)
        return np.c_[display[:, 0], height - display[:, 1]]

    def save(self, path: str | os.PathLike, *, pdf: bool = False) -> list[Path]:
        """Write the figure (format from the suffix, e.g. .png or .pdf); with ``pdf`` also ``<path>.pdf``."""
        target = Path(path)
        written = [target]
        self.figure.savefig(target, dpi=self.figure.dpi)
        if pdf and target.suffix.lower() != ".pdf":
            written.append(target.with_suffix(".pdf"))
            self.figure.savefig(written[-1], dpi=self.figure.dpi)
        return written


@dataclass(frozen=True)
class Colorbar:
    """A colour bar for one row of panels."""

    clim: tuple[float, float]
    cmap: str
    label: str


def compose(panels: Sequence[Sequence[Panel]], *, row_labels: Sequence[str] = (), column_labels: Sequence[str] = (),
            colorbars: Sequence[Colorbar | None] = (), title: str = "", name: str = "", dpi: float = 100.0) -> FigureResult:
    """Lay panels out on a grid, one image pixel per figure pixel, with labels and a colour bar per row."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    rows, columns = len(panels), max(len(row) for row in panels)
    width, height = panels[0][0].size
    row_labels = [textwrap.fill(label, width=max(14, height // 9)) for label in row_labels]  # ~7 px a character, and room
    lines = max((label.count("\n") + 1 for label in row_labels), default=0)
    gap, left, right_bar = 6, (12 + 16 * lines if row_labels else 8), (84 if any(colorbars) else 8)
    fig_w = left + columns * width + (columns - 1) * gap + right_bar
    title = textwrap.fill(title, width=max(20, int(fig_w // 9)))  # bold 12 pt: ~9 px a character
    top = (24 if column_labels else 6) + (12 + 18 * (title.count("\n") + 1) if title else 0)
    fig_h = top + rows * height + (rows - 1) * gap + 6
    figure = Figure(figsize=(fig_w / dpi, fig_h / dpi), dpi=dpi)
    if title:
        figure.text(0.5, 1.0 - 8 / fig_h, title, ha="center", va="top", fontsize=12, weight="bold")
    grid_axes: list[list[object]] = []
    for r, row in enumerate(panels):
        y0 = fig_h - top - (r + 1) * height - r * gap
        row_axes = []
        for c, panel in enumerate(row):
            x0 = left + c * (width + gap)
            axes = figure.add_axes((x0 / fig_w, y0 / fig_h, width / fig_w, height / fig_h))
            axes.imshow(panel.image, interpolation="nearest", aspect="auto")
            axes.set_xticks([])
            axes.set_yticks([])
            for spine in axes.spines.values():
                spine.set_color("0.7")
            if r == 0 and c < len(column_labels):
                axes.set_title(column_labels[c], fontsize=9)
            if panel.title:
                axes.text(0.02, 0.97, panel.title, transform=axes.transAxes, ha="left", va="top", fontsize=8,
                          bbox=dict(facecolor="white", alpha=0.7, edgecolor="none", pad=1.5))
            row_axes.append(axes)
        if r < len(row_labels):
            figure.text((left - 6) / fig_w, (y0 + height / 2) / fig_h, row_labels[r], rotation=90,
                        ha="right", va="center", fontsize=10, multialignment="center")
        if r < len(colorbars) and colorbars[r] is not None:
            bar = colorbars[r]
            x_bar = left + columns * width + (columns - 1) * gap + 10
            cax = figure.add_axes((x_bar / fig_w, (y0 + 0.08 * height) / fig_h, 12 / fig_w, 0.84 * height / fig_h))
            figure.colorbar(ScalarMappable(norm=Normalize(*bar.clim), cmap=bar.cmap), cax=cax)
            cax.set_ylabel(bar.label, fontsize=8)
            cax.tick_params(labelsize=7)
        grid_axes.append(row_axes)
    return FigureResult(figure, [list(row) for row in panels], grid_axes, name)



# ---------------------------------------------------------------- helpers shared by the figures


def spacing_of(fields: Mapping) -> float:
    """The particle spacing a frame's field data records (a PipelineError where it has none)."""
    spacing = fields.get("spacing")
    if spacing is None:
        raise PipelineError("the frame has no 'spacing' field data (not written by turbsph?)")
    return float(spacing)


def data_bounds(point_sets: Sequence[np.ndarray], *, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The box around several point sets (pad metres on each side); a unit box if all are empty."""
    nonempty = [np.asarray(p, np.float64).reshape(-1, 3) for p in point_sets if len(p)]
    if not nonempty:
        return np.zeros(3), np.ones(3)
    stacked = np.concatenate(nonempty)
    return stacked.min(axis=0) - pad, stacked.max(axis=0) + pad


def shared_range(values: Sequence[np.ndarray], *, percentile: float = 99.5) -> tuple[float, float]:
    """A colour range 0..(percentile of all values together); (0, 1) when they are all zero or empty."""
    flat = np.concatenate([np.asarray(v, np.float64).reshape(-1) for v in values]) if values else np.zeros(0)
    flat = flat[np.isfinite(flat)]
    top = float(np.percentile(flat, percentile)) if flat.size else 0.0
    if top <= 0.0:
        top = float(flat.max()) if flat.size and flat.max() > 0 else 1.0
    return 0.0, top


def default_frames(name: str, last_frame: int) -> tuple[list[int], bool]:
    """The frames figure ``name`` shows without ``--frames``: the paper's, or, where the run ends before the
    paper's last one, the paper's scaled so that its last frame is the run's (``scaled`` True).

    >>> default_frames("figure5", 150)
    ([74, 99, 125, 150], True)
    """
    paper = [int(f) for f in PAPER_FRAMES[name]]
    if last_frame >= max(paper):
        return paper, False
    scale = max(int(last_frame), 0) / max(paper)
    return sorted({int(round(f * scale)) for f in paper}), True


def scene_name(series: Series) -> str:
    """The scene a series is of, from its ``.pvd`` name, for figure titles."""
    return series.source.stem if series.source is not None else "series"


def frame_title(number: int, time: float) -> str:
    """A panel's label: the frame number and its simulated time."""
    return f"frame {number}  (t = {time:.2f} s)"


def check_frames(frames: Sequence[int]) -> list[int]:
    """The frames as ints; a PipelineError where there are none."""
    frames = [int(f) for f in frames]
    if not frames:
        raise PipelineError("no frames to show")
    return frames
