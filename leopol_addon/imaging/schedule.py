"""Scheduling: run independent batches in one thread or, when the caster releases the GIL
(Embree; numpy's array operations release it too), in two — the caller's and one worker of a
shared pool. Batches touch disjoint outputs, so no step needs a lock."""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")

_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    """The shared worker threads (made once: a thread per render costs more than a small
    render's shading)."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="leopol-render")
        return _POOL


def run_batches(step: Callable[[T], R], items: Sequence[T], threads: int) -> list[R]:
    """``[step(item) for item in items]``, in ``threads`` (1 or 2) threads taking the items in
    turn; results in item order. An error in either thread ends the run with that error
    (the other thread stops at its next item)."""
    if threads < 2 or len(items) < 2:
        return [step(item) for item in items]
    results: list = [None] * len(items)
    nxt = iter(range(len(items)))
    take = threading.Lock()
    failed = threading.Event()

    def work() -> None:
        while not failed.is_set():
            with take:
                i = next(nxt, None)
            if i is None:
                return
            try:
                results[i] = step(items[i])
            except BaseException:
                failed.set()
                raise

    other = _pool().submit(work)
    try:
        work()
    finally:
        error = other.exception()
    if error is not None:
        raise error
    return results
