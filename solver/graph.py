"""Frames on captured graphs: the capture levels, their cache and fallback, and the device-side loops.

Levels, tried from the top: a whole frame (:data:`GRAPH_FRAME`, CPU only: the step loop and the PCISPH
iterations are device-side ``wp.capture_while`` loops, one launch and one host read per frame), one
step (:data:`GRAPH_STEP`, what CUDA gets: the host checks the time between captured steps, PCISPH still
iterates on the device), none (:data:`GRAPH_NONE`, the host loop). A level the device cannot capture or
instantiate falls back to the next with a one-line warning. The fluid cell grid is built eagerly before
each captured step: Warp's radix sort acquires a temporary buffer that a captured CUDA graph cannot
own (on an H100 the frame level failed to instantiate, and steps captured with the build inside went
wrong once another grid was rebuilt between replays). A graph bakes its launch dimensions in, so graphs
are cached by (particle count, instant-kernel count); everything else that changes between replays
lives on the device.
"""

from __future__ import annotations

import warnings
from typing import Callable

import warp as wp

from .advection import frame_loop_continue, frame_loop_start

GRAPH_FRAME, GRAPH_STEP, GRAPH_NONE = 2, 1, 0
CACHED_GRAPHS = 8  # instant-kernel counts change every frame: keep a few graphs, not all


class GraphRunner:
    """Captures, caches and launches the step (or frame) graphs of one simulation.

    Parameters
    ----------
    state, launch : the simulation's state and launcher.
    top_level : the highest level to try (:data:`GRAPH_FRAME` or :data:`GRAPH_STEP`), or :data:`GRAPH_NONE`.
    step_passes : the step's passes with device-side loops (captured as they are).
    first_half_count : how many of them make the step's first half (the frames are taken after it).
    build_grid : builds the fluid cell grid (never captured on CUDA).
    overflow_flags : the neighbour searches' overflow flags (the frame loop stops on them).
    key : the launch dimensions a graph bakes in (a tuple, the particle count first), read before each launch.
    max_steps_per_frame : the frame loop's step guard.
    read_totals : folds device-side counters into the host stats (``frame_end`` flag).
    """

    def __init__(self, *, state, launch, top_level: int, step_passes: list, first_half_count: int, build_grid: Callable[[], None],
                 overflow_flags, key: Callable[[], tuple], max_steps_per_frame: int, read_totals: Callable[[bool], None], reason=None):
        self.state, self.launch = state, launch
        self.level = top_level
        self.reason = reason
        self.parts = {"step": step_passes, "first_half": step_passes[:first_half_count], "second_half": step_passes[first_half_count:]}
        self.build_grid = build_grid
        # frame_loop_continue reads three (fluid, fluid -> boundary, wall -> fluid): a missing one repeats the last
        self.overflow_flags = (list(overflow_flags) + [overflow_flags[-1]] * 3)[:3]
        self.key = key
        self.max_steps_per_frame = int(max_steps_per_frame)
        self.read_totals = read_totals
        self.kernels_loaded = False  # graphs are captured only once a host-loop frame has loaded every kernel
        self._graphs: dict = {}
        self._launched = set()  # levels whose graphs have run once (a later failure is a real error, not capability)
        dev = state.device
        self.keep_stepping = wp.zeros(1, dtype=wp.int32, device=dev)
        self.frame_first_step = wp.zeros(1, dtype=wp.int64, device=dev)

    @property
    def active(self) -> bool:
        return self.level != GRAPH_NONE

    def _downgrade(self, err: BaseException, what: str) -> None:
        """This device cannot run graphs of this level: one warning, then the next level down."""
        detail = f"{type(err).__name__}: {' '.join(str(err).split())[:200]}"
        self.level -= 1
        self.reason = f"{what} failed ({detail})"
        then = "one captured graph per step" if self.level == GRAPH_STEP else "the host loop"
        warnings.warn(f"{self.reason}; running {then} instead", RuntimeWarning, stacklevel=5)

    def _step(self, part: str = "step") -> None:
        for _, run in self.parts[part]:
            run()

    def _frame_body(self) -> None:
        s = self.state
        self.build_grid()  # inside the captured loop: the frame level is CPU-only
        self._step()
        self.launch(frame_loop_continue, 1,
                    [s.last_step, s.flags, *self.overflow_flags, s.step_count, self.frame_first_step,
                     wp.int64(self.max_steps_per_frame), self.keep_stepping])

    def _capture(self, level: int, part: str = "step"):
        """The cached graph of ``level`` (of the step's ``part`` at the step level) for the current launch dimensions,
        captured on first use (None: cannot).

        Nothing runs while capturing, so a failed capture changes no state."""
        dims = self.key()
        key = (level, part, *(dims[:1] if part == "second_half" else dims))  # the drift and shifting launch over particles only
        graph = self._graphs.get(key)
        if graph is not None:
            return graph
        s = self.state

        def frame_body():
            self.launch(frame_loop_start, 1, [s.sim_time, s.frame_end, s.step_count, self.frame_first_step, self.keep_stepping])
            wp.capture_while(self.keep_stepping, self._frame_body)

        try:
            with wp.ScopedCapture(device=s.device) as capture:
                frame_body() if level == GRAPH_FRAME else self._step(part)
        except Exception as err:  # e.g. a driver without conditional graph nodes
            self._downgrade(err, "graph capture")
            return None
        if len(self._graphs) >= CACHED_GRAPHS:
            self._graphs.pop(next(iter(self._graphs)))
        self._graphs[key] = capture.graph
        return capture.graph

    def _launch_graph(self, graph) -> bool:
        """Launch ``graph``; False (and a level down) if its first launch cannot even be instantiated.

        CUDA instantiates a graph at its first launch, before anything runs, so such a failure (e.g.
        memory-allocation nodes inside a conditional body) leaves the state as it was."""
        if self.level in self._launched:
            wp.capture_launch(graph)
            return True
        try:
            wp.capture_launch(graph)
        except RuntimeError as err:
            self._graphs = {k: g for k, g in self._graphs.items() if g is not graph}
            self._downgrade(err, "graph launch")
            return False
        self._launched.add(self.level)
        return True

    def step(self, part: str = "step") -> bool:
        """One step (or its ``first_half`` or ``second_half``) as a captured graph, the fluid grid built eagerly first
        where the part queries neighbours; False: this device cannot (the level went down, nothing ran) - run the
        host passes instead."""
        graph = self._capture(GRAPH_STEP, part)
        if graph is None:
            return False
        if part != "second_half":
            self.build_grid()
        return self._launch_graph(graph)

    def frame(self) -> int | None:
        """The whole frame as one graph launch; the steps it took, or None (this level failed, one down)."""
        graph = self._capture(GRAPH_FRAME)
        if graph is None:
            return None
        steps_before = int(self.state.step_count.numpy()[0])
        if not self._launch_graph(graph):
            return None
        steps = int(self.state.step_count.numpy()[0]) - steps_before
        if steps:
            self.read_totals(True)
        return steps
