"""Stop requests for a running simulation: set from anywhere, honoured by the engine.

A signal handler (Ctrl-C, SIGTERM) or a budget calls `request_stop(reason)`; it only records
the request, because a Python exception raised while compiled code runs can crash the process.
The engine calls `check()` between its calls into compiled code (each bounded in length, so a
request is seen within a fraction of a second) and `check()` raises `RunStopped`, which the
engine turns into a result marked failed with every sample taken so far.
"""

from __future__ import annotations


class RunStopped(Exception):
    """The run was asked to stop (interrupted, terminated, out of budget)."""

    def __init__(self, reason: str, exit_code: int = 1):
        super().__init__(reason)
        self.reason = reason
        self.exit_code = exit_code


_request: RunStopped | None = None


def request_stop(reason: str, exit_code: int = 1) -> None:
    """Ask the running simulation to stop at its next check (the first request wins)."""
    global _request
    if _request is None:
        _request = RunStopped(reason, exit_code)


def stop_requested() -> RunStopped | None:
    return _request


def check() -> None:
    """Raise the pending stop request, if any."""
    if _request is not None:
        raise _request


def reset() -> None:
    global _request
    _request = None
