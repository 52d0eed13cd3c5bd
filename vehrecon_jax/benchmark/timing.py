"""Measuring: compile time, warm-up, medians over repeats, memory, and the machine.

Every timed JAX call is compiled ahead of time (``jit(f).lower(*args).compile()``, timed as the
compile time), run ``warmup`` times untimed, then ``repeats`` times with
``jax.block_until_ready``; the median wall-clock time is the figure. The process CPU time
(``time.process_time``: all threads of this process) is recorded beside it: on a machine shared
with other jobs wall-clock time is inflated by waiting for a core, CPU time much less.

Memory: XLA's own buffer assignment of each executable (``memory_analysis().temp_size_in_bytes``,
the scratch space one call needs), the process's peak resident set (``/proc/self/status``
``VmHWM``, monotone over the run) and, for the host baselines, ``tracemalloc``'s peak of Python
allocations.
"""

from __future__ import annotations

import math
import os
import platform
import resource
import statistics
import sys
import time
import tracemalloc
from collections.abc import Callable
from typing import NamedTuple

import jax
import numpy as np


class Timing(NamedTuple):
    """Result of :func:`time_jitted` / :func:`time_host` (seconds per call, medians)."""

    seconds: float
    cpu_seconds: float
    compile_seconds: float
    repeats: int
    all_seconds: tuple[float, ...]
    temp_bytes: int | None
    output: object = None  # the last call's result (not part of the report)

    def as_dict(self) -> dict:
        return {
            "seconds": self.seconds,
            "cpu_seconds": self.cpu_seconds,
            "compile_s": self.compile_seconds,
            "repeats": self.repeats,
            "all_seconds": list(self.all_seconds),
            "xla_temp_bytes": self.temp_bytes,
        }


def _temp_bytes(compiled) -> int | None:
    try:
        return int(compiled.memory_analysis().temp_size_in_bytes)
    except (AttributeError, NotImplementedError, TypeError, RuntimeError):
        return None


def compile_jitted(fn: Callable, *args):
    """(compiled executable, seconds spent tracing, lowering and compiling ``jit(fn)``)."""
    start = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return compiled, time.perf_counter() - start


def time_jitted(fn: Callable, *args, repeats: int = 5, warmup: int = 1) -> Timing:
    """Compiles ``jit(fn)`` for ``args``, warms up, returns medians over ``repeats`` calls."""
    compiled, compile_seconds = compile_jitted(fn, *args)
    for _ in range(warmup):
        jax.block_until_ready(compiled(*args))
    return _repeat(lambda: compiled(*args), repeats, compile_seconds, _temp_bytes(compiled))


def time_calls(
    call: Callable[[], object], repeats: int = 5, warmup: int = 1, budget_s: float = math.inf
) -> Timing:
    """Medians of ``call()`` (already compiled or host code); the first ``warmup`` calls untimed.

    At most ``repeats`` timed calls, fewer when they have taken more than ``budget_s`` in all
    (at least one; the number made is recorded). The warm-up's wall time minus the median is
    reported as ``compile_seconds`` (for a call that compiles on first use, the
    compile-and-first-run overhead).
    """
    first = 0.0
    for index in range(warmup):
        start = time.perf_counter()
        jax.block_until_ready(call())
        if index == 0:
            first = time.perf_counter() - start
    timing = _repeat(call, repeats, 0.0, None, budget_s)
    return timing._replace(compile_seconds=max(first - timing.seconds, 0.0) if warmup else 0.0)


def _repeat(call, repeats: int, compile_seconds: float, temp_bytes, budget_s=math.inf) -> Timing:
    walls, cpus, output = [], [], None
    for _ in range(max(1, repeats)):
        wall, cpu = time.perf_counter(), time.process_time()
        output = jax.block_until_ready(call())
        cpus.append(time.process_time() - cpu)
        walls.append(time.perf_counter() - wall)
        if sum(walls) > budget_s:
            break
    return Timing(
        seconds=statistics.median(walls),
        cpu_seconds=statistics.median(cpus),
        compile_seconds=compile_seconds,
        repeats=len(walls),
        all_seconds=tuple(walls),
        temp_bytes=temp_bytes,
        output=output,
    )


def time_host_per_item(
    call: Callable[[int], object],
    n_items: int,
    budget_s: float,
    min_items: int = 1,
    trace_memory: bool = False,
) -> tuple[Timing, int | None]:
    """Median seconds of ``call(i)`` over items i = 0, 1, ... until ``n_items`` or the budget.

    For slow host baselines (one particle per call): at least ``min_items`` calls, then as many
    as fit into ``budget_s``. With ``trace_memory``, one extra untimed call under tracemalloc
    gives the peak of Python allocations (bytes; None without): tracing slows allocation-heavy
    Python several-fold, so it never runs during the timed calls.
    """
    peak = None
    if trace_memory:
        tracemalloc.start()
        try:
            call(0)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
    walls, cpus = [], []
    begin = time.perf_counter()
    for index in range(n_items):
        wall, cpu = time.perf_counter(), time.process_time()
        call(index)
        cpus.append(time.process_time() - cpu)
        walls.append(time.perf_counter() - wall)
        if index + 1 >= min_items and time.perf_counter() - begin > budget_s:
            break
    timing = Timing(
        seconds=statistics.median(walls),
        cpu_seconds=statistics.median(cpus),
        compile_seconds=0.0,
        repeats=len(walls),
        all_seconds=tuple(walls),
        temp_bytes=None,
    )
    return timing, peak


def peak_rss_bytes() -> int:
    """The process's peak resident set size so far (VmHWM; ru_maxrss where /proc is absent)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def current_rss_bytes() -> int:
    """The process's resident set size now (VmRSS), 0 where /proc is absent."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _cpu_flags() -> list[str]:
    wanted = ("avx2", "avx512f", "fma", "avx512_bf16", "amx_tile")
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("flags"):
                    have = set(line.split(":", 1)[1].split())
                    return [flag for flag in wanted if flag in have]
    except OSError:
        pass
    return []


def _memory_total_bytes() -> int | None:
    try:
        with open("/proc/meminfo", encoding="ascii") as info:
            for line in info:
                if line.startswith("MemTotal:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _caches() -> dict:
    """Cache sizes of CPU 0 by level and type, as the kernel reports them (e.g. "L2": "2048K")."""
    out = {}
    root = "/sys/devices/system/cpu/cpu0/cache"
    try:
        for entry in sorted(os.listdir(root)):
            if not entry.startswith("index"):
                continue
            with (
                open(f"{root}/{entry}/level", encoding="ascii") as level,
                open(f"{root}/{entry}/type", encoding="ascii") as kind,
                open(f"{root}/{entry}/size", encoding="ascii") as size,
            ):
                kind_text = kind.read().strip()
                suffix = "" if kind_text == "Unified" else kind_text[0].lower()
                out[f"L{level.read().strip()}{suffix}"] = size.read().strip()
    except OSError:
        pass
    return out


def _cpus_available() -> int | None:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def load_average() -> list[float]:
    try:
        return [float(x) for x in os.getloadavg()]
    except OSError:
        return []


def machine_info() -> dict:
    """What a reader needs to judge the timings: CPU, cores, load, library versions, flags."""
    return {
        "cpu": _cpu_model(),
        "cpu_flags": _cpu_flags(),
        "caches_per_core": _caches(),
        "logical_cpus": os.cpu_count(),
        "cpus_available": _cpus_available(),
        "memory_total_bytes": _memory_total_bytes(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "jax": jax.__version__,
        "numpy": np.__version__,
        "jax_devices": [str(d) for d in jax.devices()],
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "load_average_start": load_average(),
    }
