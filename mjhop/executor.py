"""Where a study's tasks run: local processes by default, or a Dask cluster reached at a scheduler address."""

from __future__ import annotations

from urllib.parse import urlsplit

from mjhop.errors import UserInputError

DASK_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss", "inproc")
CONNECT_TIMEOUT_S = 10.0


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
