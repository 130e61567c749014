"""What every component of a step shares: the launcher and the shape of a pass.

A *pass* is ``(name, run)``: ``run()`` enqueues its launches, ``name`` is its row in the per-pass
profile. Components (pressure solvers, the turbulence method, emitters) are *pass providers*: they
own their arrays and return their passes; :class:`~solver.simulation.Simulation` strings them into
the step of the paper's Figure 1.

Range launches on the CPU. Warp's CPU backend runs one launch on one thread (a serial loop over the
launch index), so a step would use one core. A kernel marked :func:`range_safe` gets a *range twin*:
the same kernel with an extra last argument ``first: int`` and ``i = wp.tid()`` read as
``i = wp.tid() + first`` (generated from the kernel's own source; the kernel and its call sites stay as
they are). On a CPU device :class:`Launcher` splits such a launch into contiguous index ranges (up to
``RANGES_PER_THREAD`` per thread), launches the twin once per range from ``threads`` threads (this one
and a persistent pool; a Warp CPU launch is a ctypes call, which releases the GIL) and joins them before
it returns, so the passes keep their order. Every particle is
still computed by the same code from the same inputs, so the results are bitwise those of one launch.
Kernels not marked (atomics, scatters, prefix sums, reductions: anything whose result depends on the
order in which indices run) launch whole, as before. CUDA launches, and any launch while a graph is being
captured, are one launch of the unchanged kernel.

Rule for marking a kernel range-safe: index i writes only its own slots (``out[i]``), reads anything
that no index of the same launch writes, and uses no atomics (Warp's CPU atomics are plain
read-modify-writes: two ranges hitting one address would race). ``docs/architecture.md``, "Range
launches on the CPU", has the pattern.
"""

from __future__ import annotations

import ast
import inspect
import itertools
import math
import os
import threading
import time
import types
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable

import warp as wp

Pass = tuple[str, Callable[[], None]]

#: environment variable: CPU threads per range launch (default: every core this process may run on)
THREADS_ENV = "TURBSPH_CPU_THREADS"
#: fewest launch indices per range: a smaller launch runs whole (a range launch costs ~20 us of Python)
MIN_PER_RANGE = 256
#: index ranges per thread: the threads take ranges as they come free, so a thread that the OS holds back
#: (another process on its core), or a range of costlier particles, leaves the rest to the others
RANGES_PER_THREAD = 4
#: serial launches timed (after the first, which loads the module) before a kernel is split; the fastest counts
TIMED_LAUNCHES = 3
#: a launch whose serial run is estimated below this [s] runs whole: waking a pool thread costs tens of us on
#: an idle machine and a scheduler slice on a busy one (measured on the 2-core VM: a 0.2 ms kick became 1.2 ms)
MIN_SPLIT_SECONDS = 1.0e-3
RANGE_ARG = "first"
_TWIN = "_turbsph_range_twin"
_MIN_PER_RANGE = "_turbsph_min_per_range"


def cpu_count() -> int:
    """Cores this process may run on (its CPU affinity where the OS has one, else os.cpu_count())."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def default_cpu_threads() -> int:
    """Threads per CPU range launch: ``TURBSPH_CPU_THREADS`` if set (>= 1), else :func:`cpu_count`."""
    text = os.environ.get(THREADS_ENV, "").strip()
    if not text:
        return cpu_count()
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{THREADS_ENV} must be a whole number >= 1, got {text!r}")
    return n


class _OffsetTid(ast.NodeTransformer):
    """``i = wp.tid()`` -> ``i = wp.tid() + first``, and ``first: int`` appended to the kernel's arguments."""

    def __init__(self, name: str):
        self.name = name
        self.rewritten = 0
        self.depth = 0

    @staticmethod
    def _is_tid(node) -> bool:
        f = getattr(node, "func", None)
        return isinstance(node, ast.Call) and not node.args and not node.keywords and (
            (isinstance(f, ast.Attribute) and f.attr == "tid") or (isinstance(f, ast.Name) and f.id == "tid"))

    def visit_FunctionDef(self, node):
        self.depth += 1
        self.generic_visit(node)
        self.depth -= 1
        if self.depth == 0:
            node.args.args.append(ast.arg(arg=RANGE_ARG, annotation=ast.Name(id="int", ctx=ast.Load())))
        return node

    def visit_Assign(self, node):
        if self._is_tid(node.value):
            if len(node.targets) != 1 or not isinstance(node.targets[0], ast.Name):
                raise TypeError(f"range_safe({self.name}): wp.tid() must be assigned to one name (a 1-D launch)")
            self.rewritten += 1
            node.value = ast.BinOp(left=node.value, op=ast.Add(), right=ast.Name(id=RANGE_ARG, ctx=ast.Load()))
            return node
        return self.generic_visit(node)

    def visit_Call(self, node):
        if self._is_tid(node):  # a wp.tid() that is not ``i = wp.tid()`` would escape the offset
            raise TypeError(f"range_safe({self.name}): use wp.tid() only as 'i = wp.tid()'")
        return self.generic_visit(node)


def range_safe(kernel=None, *, per_range_atomics: bool = False, min_per_range: int | None = None):
    """Mark a 1-D kernel as safe to launch in index ranges (see the module docstring); returns the kernel.

    Use as a decorator above the ``wp.kernel`` decorator (or call it on a kernel a factory makes). The twin is made here,
    in the kernel's own module, so the module compiles once with both. A kernel whose source mentions an
    atomic is refused unless ``per_range_atomics``: the caller then gives every range its own atomic
    targets (:meth:`Launcher.ranges`, as the neighbour search does with its overflow flag). ``min_per_range``: the
    fewest indices a range of this kernel takes, for kernels whose every index is a long walk (a few hundred instant
    kernels, each over ~1,000 particles); it wins over the launcher's ``min_per_range`` (default :data:`MIN_PER_RANGE`).
    """
    if kernel is None:
        return lambda k: range_safe(k, per_range_atomics=per_range_atomics, min_per_range=min_per_range)
    if min_per_range is not None:
        setattr(kernel, _MIN_PER_RANGE, max(1, int(min_per_range)))
    if getattr(kernel, _TWIN, None) is not None:
        return kernel
    func = kernel.func
    name = getattr(kernel, "key", func.__name__)
    if "atomic_" in kernel.adj.source and not per_range_atomics:
        raise TypeError(f"range_safe({name}): the kernel uses atomics; ranges would race on the CPU")
    sig = inspect.signature(func)
    if RANGE_ARG in sig.parameters:
        raise TypeError(f"range_safe({name}): the kernel already has an argument named {RANGE_ARG!r}")
    twin = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
    twin.__qualname__ = func.__qualname__ + "_range"
    twin.__module__ = func.__module__
    twin.__signature__ = sig.replace(parameters=[*sig.parameters.values(),
                                                 inspect.Parameter(RANGE_ARG, inspect.Parameter.POSITIONAL_OR_KEYWORD, annotation=int)])
    twin.__annotations__ = {**func.__annotations__, RANGE_ARG: int}
    rewrite = _OffsetTid(name)
    tree = rewrite.visit(ast.parse(kernel.adj.source))
    if rewrite.rewritten != 1:
        raise TypeError(f"range_safe({name}): expected one 'i = wp.tid()', found {rewrite.rewritten}")
    tree.body[0].decorator_list = []
    # the rewritten text as the twin's source: Warp hashes a kernel's source text, so the cache sees the rewrite
    ranged = wp.Kernel(twin, key=f"{kernel.key}_range", module=kernel.module, options=dict(kernel.options), source=ast.unparse(tree))
    setattr(kernel, _TWIN, ranged)
    return kernel


def range_twin(kernel):
    """The kernel's range twin (one more argument, ``first``), or None for a kernel not marked range-safe."""
    return getattr(kernel, _TWIN, None)


_pools: dict[int, ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def _pool(workers: int) -> ThreadPoolExecutor:
    """One persistent pool per size for the whole process (its threads sleep between launches)."""
    with _pools_lock:
        pool = _pools.get(workers)
        if pool is None:
            pool = _pools[workers] = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="turbsph-range")
        return pool


def split_bounds(dim: int, parts: int) -> list[int]:
    """``parts + 1`` bounds of contiguous, nearly equal index ranges covering [0, dim)."""
    return [dim * r // parts for r in range(parts + 1)]


@dataclass(frozen=True)
class Launcher:
    """``launch(kernel, dim, inputs)`` on one device with one CUDA block size; on the CPU, range-safe kernels
    run in ``threads`` index ranges at once (the module docstring).

    ``threads``: CPU threads per launch; None (default) reads ``TURBSPH_CPU_THREADS``, else every core this
    process may use (:func:`default_cpu_threads`); always 1 on CUDA. 1 is the serial path of old.
    ``min_per_range``, ``min_split_seconds``: a launch splits only into ranges of at least that many indices,
    and only when its serial time (the fastest of its 2nd to 4th launches, run serially) is at least that long.
    """

    device: object
    block_dim: int = 256
    threads: int | None = None
    min_per_range: int = MIN_PER_RANGE
    min_split_seconds: float | None = None  # None: MIN_SPLIT_SECONDS
    # per range twin: (serial launches timed so far, the fastest serial seconds per index)
    _cost: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        dev = wp.get_device(self.device)
        object.__setattr__(self, "device", dev)
        n = 1 if dev.is_cuda else (default_cpu_threads() if self.threads is None else int(self.threads))
        if n < 1:
            raise ValueError(f"Launcher threads must be >= 1, got {self.threads!r}")
        object.__setattr__(self, "threads", n)
        if self.min_split_seconds is None:
            object.__setattr__(self, "min_split_seconds", MIN_SPLIT_SECONDS)

    def __call__(self, kernel, dim: int, inputs: list, block_dim: int | None = None) -> None:
        self.ranges(kernel, dim, lambda r, n: inputs, block_dim)

    @property
    def max_ranges(self) -> int:
        """The most ranges one launch is cut into (``threads`` x :data:`RANGES_PER_THREAD`; 1 on one thread)."""
        return 1 if self.threads == 1 else self.threads * RANGES_PER_THREAD

    def range_count(self, kernel, dim) -> int:
        """How many ranges a launch of ``kernel`` over ``dim`` indices runs in (1: one whole launch): 1 on one thread,
        for a kernel not marked range-safe, while capturing a graph, and for a launch too small to gain."""
        if self.threads == 1 or range_twin(kernel) is None or not isinstance(dim, int) or self.device.is_capturing:
            return 1
        n = max(1, min(self.max_ranges, dim // getattr(kernel, _MIN_PER_RANGE, self.min_per_range)))
        timed, cost = self._cost.get(range_twin(kernel), (0, 0.0))
        if n > 1 and timed >= TIMED_LAUNCHES and cost * dim < self.min_split_seconds:
            return 1
        return n

    def ranges(self, kernel, dim: int, inputs_of: Callable[[int, int], list], block_dim: int | None = None) -> int:
        """Launch ``kernel`` over ``dim`` indices as :meth:`range_count` ranges, range r with ``inputs_of(r, n)``;
        returns n. With n == 1 it is one launch of ``kernel`` itself (``inputs_of(0, 1)``). The ranges run on
        ``threads`` threads (this one and the pool's), each taking the next range until none is left."""
        bd = self.block_dim if block_dim is None else block_dim
        n = self.range_count(kernel, dim)
        if n == 1:
            wp.launch(kernel, dim=dim, inputs=inputs_of(0, 1), device=self.device, block_dim=bd)
            return 1
        twin = range_twin(kernel)
        bounds = split_bounds(dim, n)
        args = [[*inputs_of(r, n), bounds[r]] for r in range(n)]

        def run(r):
            wp.launch(twin, dim=bounds[r + 1] - bounds[r], inputs=args[r], device=self.device, block_dim=bd)

        timed, cost = self._cost.get(twin, (-1, math.inf))
        if timed < TIMED_LAUNCHES:
            # the first launch loads (maybe compiles) the module, the next TIMED_LAUNCHES are timed: this thread only
            t0 = time.perf_counter()
            for r in range(n):
                run(r)
            seconds = (time.perf_counter() - t0) / dim
            self._cost[twin] = (timed + 1, cost if timed < 0 else min(cost, seconds))
            return n
        taken = itertools.count()  # next() on it is atomic under the GIL: each range is taken once

        def work():
            for r in iter(lambda: next(taken), None):
                if r >= n:
                    return
                run(r)

        futures = [_pool(self.threads - 1).submit(work) for _ in range(min(self.threads, n) - 1)]
        error = None
        try:
            work()
        except BaseException as err:  # join the other threads before raising
            error = err
        for f in futures:
            try:
                f.result()
            except BaseException as err:
                error = error or err
        if error is not None:
            raise error
        return n


@dataclass
class StepStats:
    """Counters since the last frame (host side)."""

    steps: int = 0
    pressure_iterations: int = 0
    max_density_error: float = 0.0
    wall_seconds: float = 0.0
    pass_seconds: dict = field(default_factory=dict)
