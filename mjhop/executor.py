"""Where a study's tasks run: local processes by default, or a Dask cluster reached at a scheduler address."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from typing import TypeVar
from urllib.parse import urlsplit

from mjhop.errors import UserInputError

DASK_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")
CONNECT_TIMEOUT_S = 10.0
T = TypeVar("T")
R = TypeVar("R")


def check_address(address: str) -> str:
    """`address` if it reads as a Dask scheduler address (SCHEME://HOST:PORT), else UserInputError."""
    parts = urlsplit(address)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in DASK_SCHEMES or not parts.hostname or (parts.scheme != "inproc" and port is None):
        raise UserInputError(f"--address {address!r}: write a Dask scheduler address, e.g. tcp://host:8786")
    return address


def dask_client(address, *, timeout_s: float = CONNECT_TIMEOUT_S):
    """A `dask.distributed.Client` connected to `address` (a string; a Client is returned as it is); a
    scheduler that does not answer within `timeout_s` is a UserInputError naming the address."""
    from dask.distributed import Client

    if not isinstance(address, str):
        return address
    check_address(address)
    try:
        return Client(address, timeout=f"{timeout_s}s")
    except (OSError, TimeoutError) as exc:
        raise UserInputError(
            f"--address {address}: no Dask scheduler answered within {timeout_s:g} s ({exc})"
        ) from None


def map_local(
    fn: Callable[[T], R],
    items: Sequence[T],
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
) -> list[R]:
    """[fn(item) for item in items], in order, on `jobs` local worker processes (spawned, so no CasADi or
    MuJoCo state is shared; in this process for jobs <= 1); progress(done, total) as each finishes. `fn` and
    the items must pickle (a module-level function, or a `functools.partial` of one) where jobs > 1."""
    out: list = [None] * len(items)
    pool = local_pool(min(jobs, len(items)))
    if pool is None:
        for i, item in enumerate(items):
            out[i] = fn(item)
            if progress:
                progress(i + 1, len(items))
        return out
    with pool:
        futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
        for done, future in enumerate(cf.as_completed(futures), start=1):
            out[futures[future]] = future.result()
            if progress:
                progress(done, len(items))
    return out


def local_pool(jobs: int) -> cf.Executor | None:
    """A pool of `jobs` local worker processes (None for jobs <= 1: run in this process).

    Workers are spawned (not forked) so no CasADi or MuJoCo state is shared; each builds its solvers once.
    """
    if jobs <= 1:
        return None
    return cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))


def local_jobs() -> int:
    """The cores this process may run on: the default for `map_local`'s jobs."""
    return max(1, len(os.sched_getaffinity(0)))
