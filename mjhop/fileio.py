"""Output files: written atomically (a reader sees the old file or the new one, never half of one), and their
places checked before any work is done for them.
"""

from __future__ import annotations

import os
import signal
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO

from mjhop.errors import UserInputError


class OutputPathError(UserInputError):
    """An output file or folder cannot be written where it was asked for; the message says why."""


def check_output_file(path: str | Path) -> Path:
    """`path` if a file can be written there, else OutputPathError: its folder is made if missing and a probe
    file is created and removed in it, so a refusal comes before the work whose result goes there."""
    path = Path(path)
    if path.is_dir():
        raise OutputPathError(f"{path}: is a folder; give a file name")
    _probe(path.parent, f"{path}: cannot be written")
    return path


def check_output_folder(path: str | Path) -> Path:
    """`path` if it is, or can be made, a folder that files can be written in; else OutputPathError."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{path}: exists and is not a folder")
    _probe(path, f"{path}: cannot be written")
    return path


def _probe(folder: Path, what: str) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".mjhop-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(f"{what} ({exc.strerror or exc})") from None


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside `path` (same suffix, so writers that go by the suffix pick the same format) for
    a writer that wants a file name; renamed over `path` when the block ends, removed when it raises (an
    interrupt included), so `path` is either the previous file or the complete new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = None
    try:
        with termination_held():
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".partial{path.suffix}")
            os.close(fd)
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write(path: Path, write: Callable[[BinaryIO], object]) -> None:
    """Write through `write(file)` into a temporary file beside `path`, then rename it over `path`."""
    path = Path(path)
    tmp = None
    try:
        with termination_held():
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes it 0600; a result file is as readable as open()'s
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise


@contextmanager
def termination_held() -> Iterator[None]:
    """SIGTERM and SIGINT held back for the block (in this thread), taken when it ends: for a step that must
    not be cut in two, such as creating a temporary file and keeping its name, or starting a writer's process
    and registering its close, where a signal in between would leave a file or a process no one cleans up."""
    held = {signal.SIGTERM, signal.SIGINT}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def jsonable(value):
    """A copy of nested dicts/lists with non-finite floats as None (JSON has no NaN) and numpy scalars as
    Python numbers."""
    import math

    import numpy as np

    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def dumps(value, **kwargs) -> str:
    """JSON text of `value` with non-finite floats as null (`jsonable`): never the NaN that JSON lacks."""
    import json

    return json.dumps(jsonable(value), allow_nan=False, **kwargs)


def read_json_record(path: Path) -> dict:
    """A cached JSON record, or {} when it is missing or damaged (the caller recomputes it)."""
    import json

    if not path.exists():
        return {}
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return {}
