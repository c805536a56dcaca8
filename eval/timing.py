"""Wall-clock timing shared by the benchmarks (`eval/bench_*.py`): one warm-up call, then repeated timed calls."""
from __future__ import annotations

import time
from collections.abc import Callable


def wall_times(fn: Callable[[], object], repeats: int, setup: Callable[[], object] | None = None,
               warmup: bool = True) -> list[float]:
    """Seconds of each of `repeats` calls of fn(); setup() runs untimed before every call (and the warm-up).

    The warm-up call (JIT compiles, GL contexts, caches) is not timed.
    """
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise ValueError(f"repeats must be an int >= 1, got {repeats!r}")
    if warmup:
        if setup is not None:
            setup()
        fn()
    times = []
    for _ in range(repeats):
        if setup is not None:
            setup()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


def best_of(fn: Callable[[], object], repeats: int = 5, setup: Callable[[], object] | None = None,
            warmup: bool = True) -> float:
    """Shortest wall time of fn() over `repeats` calls (the least disturbed by other load)."""
    return min(wall_times(fn, repeats, setup, warmup))
