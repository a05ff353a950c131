"""Stop requests for a running simulation: set from anywhere, honoured by the engine.

A signal handler (Ctrl-C, SIGTERM) or a budget calls `request_stop(reason)`; it only records
the request, because a Python exception raised while compiled code runs can crash the process.
The engine calls `check()` between its calls into compiled code (each bounded in length, so a
request is seen within a fraction of a second) and `check()` raises `RunStopped`, which the
engine turns into a result marked failed with every sample taken so far.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from contextlib import contextmanager
from typing import Callable, Iterator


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


# -- a stop's end --------------------------------------------------------------------------------
_stop_cleanups: list[Callable[[], None]] = []


def on_stop(cleanup: Callable[[], None]) -> Callable[[], None]:
    """Run `cleanup` (put a terminal's spinner away: its line cleared, the cursor shown again)
    when a stop ends the command, before its last words (`run_stop_cleanups`, `hard_exit`);
    returns what unregisters it."""
    _stop_cleanups.append(cleanup)

    def unregister() -> None:
        if cleanup in _stop_cleanups:
            _stop_cleanups.remove(cleanup)
    return unregister


def run_stop_cleanups() -> None:
    """The registered cleanups, newest first, each once; from any thread."""
    while _stop_cleanups:
        cleanup = _stop_cleanups.pop()
        try:
            cleanup()
        except Exception:  # noqa: BLE001 - ending the command matters more than a cosmetic
            pass


def hard_exit(code: int) -> None:
    """Exit at once (os._exit: no interpreter teardown, which with numba and LLVM loaded takes
    most of a second, and a batch system's grace period after SIGTERM is short), the stop's
    cleanups run and the messages flushed first. Callable from any thread."""
    run_stop_cleanups()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:  # noqa: BLE001 - a closed or broken stream: nothing more to say
            pass
    os._exit(code)


# -- signals -------------------------------------------------------------------------------------
SIGNAL_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}
HARD_EXIT_AFTER = 3  # signals: a run that ignores this many requests is left without a result


def exit_code_of(signum: int) -> int:
    """The shell's convention: 128 + the signal number (SIGINT 130, SIGTERM 143)."""
    return 128 + int(signum)


def signal_reason(signum: int) -> str:
    """Why a run that a signal stopped failed, as its result's message says it."""
    if signum == signal.SIGINT:
        return "interrupted by SIGINT (Ctrl-C)"
    return f"terminated by {SIGNAL_NAMES.get(signum, f'signal {signum}')}"


def _on_signal(signum: int, frame: object) -> None:
    """Only records the request (a Python exception raised while compiled code runs can crash
    the process); a run that has not stopped after HARD_EXIT_AFTER signals is abandoned."""
    global _signals_seen, _compile_interrupt
    _signals_seen += 1
    name = SIGNAL_NAMES.get(signum, f"signal {signum}")
    request_stop(signal_reason(signum), exit_code_of(signum))
    if _compiling > 0 and _raise_while_compiling is not None and _raise_while_compiling():
        _compile_interrupt = CompileInterrupted(_request)
        raise _compile_interrupt
    if _signals_seen >= HARD_EXIT_AFTER:
        os.write(2, f"propdyn: {name} {_signals_seen} times and the run has not stopped; "
                    "exiting without a result\n".encode())
        hard_exit(exit_code_of(signum))


_signals_seen = 0


# -- a signal while numba compiles ----------------------------------------------------------------
class CompileInterrupted(BaseException):
    """A signal while numba compiles a kernel, when nothing would be lost: raised at once by
    the handler. Compiling takes minutes on a cold cache and runs only Python and LLVM, where
    raising is safe. A BaseException: numba's compiler catches Exception (a typing error is
    reported later), never this; numba writes a cache entry whole or not at all."""

    def __init__(self, stop: RunStopped):
        super().__init__(stop.reason)
        self.stop = stop


_compiling = 0  # numba compilations in progress (nested: a kernel compiles its callees)
_raise_while_compiling: Callable[[], bool] | None = None
_compile_interrupt: CompileInterrupted | None = None  # raised by _on_signal in this context


def reraise_compile_interrupt(exc: Exception) -> None:
    """Raised inside one of LLVM's ctypes callbacks, a CompileInterrupted is swallowed there
    (printed as unraisable) and numba fails later with an error of its own ("no compiled
    object yet for <Library ...>"): that error is the signal's stop, re-raised here."""
    if _compile_interrupt is not None:
        raise _compile_interrupt from exc


COMPILE_STOP_GRACE = 0.3  # [s] from a signal during a compile to the watchdog's own stop


class _CompileWatchdog:
    """A signal's stop during a compile while one of LLVM's C calls holds the main thread.

    Python runs a signal handler only between the main thread's bytecodes, and a cold
    compile's longest calls into LLVM (optimising one kernel, generating its code) last
    seconds, over ten on a loaded machine. The C handler writes the signal's number to a pipe
    at once (signal.set_wakeup_fd); this thread reads it, and if COMPILE_STOP_GRACE later a
    compilation still runs with nothing to lose and the main thread has not ended the phase
    (CompileInterrupted out of the context), it records the stop and calls `abandon(stop)`,
    which ends the run (a failed result without samples) and the process (`hard_exit`).
    Whichever of the two threads claims the end first ends the run; the other waits."""

    def __init__(self, nothing_to_lose: Callable[[], bool],
                 abandon: Callable[[RunStopped], None]):
        self._nothing_to_lose = nothing_to_lose
        self._abandon = abandon
        self._claim = threading.Lock()
        self._abandoned = threading.Event()
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)  # (set_wakeup_fd's requirement)
        self._previous_fd = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._thread = threading.Thread(target=self._watch, name="propdyn-compile-watchdog",
                                        daemon=True)
        self._thread.start()

    def close(self) -> None:
        """The main thread ends the phase; if the watchdog is ending the run, it waits for the
        process to exit (only a test's `hard_exit` returns: then it goes on)."""
        if not self._claim.acquire(blocking=False):
            while not self._abandoned.wait(0.1):
                pass
        signal.set_wakeup_fd(self._previous_fd)
        os.close(self._write)  # the watchdog reads the end of its pipe
        self._thread.join(timeout=1.0)
        os.close(self._read)

    def _watch(self) -> None:
        while True:
            try:
                data = os.read(self._read, 64)
            except OSError:
                return
            if not data:
                return
            signums = [signum for signum in data if signum in SIGNAL_NAMES]
            if signums and self._main_thread_held():
                request_stop(signal_reason(signums[0]), exit_code_of(signums[0]))
                try:
                    self._abandon(stop_requested())
                finally:
                    hard_exit(stop_requested().exit_code)
                    self._abandoned.set()
                return

    def _main_thread_held(self) -> bool:
        """After the grace, still compiling with nothing to lose, and the end is ours."""
        deadline = time.monotonic() + COMPILE_STOP_GRACE
        while time.monotonic() < deadline:
            if self._claim.locked():
                return False
            time.sleep(0.02)
        return (_compiling > 0 and self._nothing_to_lose()
                and self._claim.acquire(blocking=False))


@contextmanager
def interruptible_compiles(nothing_to_lose: Callable[[], bool],
                           abandon: Callable[[RunStopped], None] | None = None
                           ) -> Iterator[None]:
    """While inside, a SIGINT / SIGTERM (`stop_on_signals`) during a numba compilation raises
    `CompileInterrupted` at once if `nothing_to_lose()` (e.g. no sample taken yet); otherwise,
    and outside compilations, it only requests the stop. With `abandon` (main thread only): if
    one long C call of LLVM's keeps the main thread from the handler, `abandon(stop)` ends the
    run from a watchdog thread instead (`_CompileWatchdog`). Imports numba."""
    global _raise_while_compiling, _compile_interrupt
    from numba.core import event

    class _Depth(event.Listener):
        def on_start(self, _event):
            global _compiling
            _compiling += 1

        def on_end(self, _event):
            global _compiling
            _compiling -= 1

    listener = _Depth()
    event.register("numba:compile", listener)
    _raise_while_compiling = nothing_to_lose
    _compile_interrupt = None
    previous_hook = sys.unraisablehook
    interrupted = False

    def _quiet(unraisable) -> None:
        # swallowed by a ctypes callback: handled as above; and, once a compile was
        # interrupted, the finalizers of llvmlite objects it left half-built (their __del__
        # fails, e.g. "'OutputString' object has no attribute '_ptr'", whenever the garbage
        # collector gets to them): the user asked for the stop and has the failed result
        if isinstance(unraisable.exc_value, CompileInterrupted) or (
                (interrupted or _compile_interrupt is not None) and _in_llvmlite(unraisable)):
            return
        previous_hook(unraisable)

    sys.unraisablehook = _quiet
    watchdog = (_CompileWatchdog(nothing_to_lose, abandon) if abandon is not None
                and threading.current_thread() is threading.main_thread() else None)
    try:
        yield
    except Exception as exc:
        reraise_compile_interrupt(exc)
        raise
    finally:
        if watchdog is not None:
            watchdog.close()
        interrupted = _compile_interrupt is not None
        if not interrupted:  # (else kept for the half-built objects, collected any time later)
            sys.unraisablehook = previous_hook
        _raise_while_compiling = None
        _compile_interrupt = None
        event.unregister("numba:compile", listener)


def _in_llvmlite(unraisable) -> bool:
    """An unraisable exception from llvmlite's own code (a finalizer of its objects)."""
    where = getattr(unraisable.object, "__module__", None) or ""
    tb = unraisable.exc_traceback
    while not where.startswith("llvmlite") and tb is not None:
        where = tb.tb_frame.f_globals.get("__name__", "")
        tb = tb.tb_next
    return where.startswith("llvmlite")


@contextmanager
def stop_on_signals(signums: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """While inside: SIGINT and SIGTERM ask the run to stop (see `_on_signal`). Starts with no
    request pending; restores the previous handlers after. Main thread only (elsewhere: no-op)."""
    global _signals_seen
    reset()
    _signals_seen = 0
    with _handling(signums, _on_signal):
        yield


@contextmanager
def _handling(signums, handler) -> Iterator[None]:
    """`handler` for `signums` while inside, the previous handlers restored after; main
    thread only (signal.signal refuses others: there, a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.signal(signum, handler) for signum in signums}
    try:
        yield
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


def on_signals(handler: Callable[[int, object], None]):
    """`handler` for SIGINT and SIGTERM while inside (main thread only), the previous ones
    restored after."""
    return _handling(tuple(SIGNAL_NAMES), handler)


def exit_on_signals() -> None:
    """Until a command installs its own handling: SIGINT or SIGTERM exits at once, 130 / 143,
    without a traceback (the console script's start, before anything is written)."""
    if threading.current_thread() is not threading.main_thread():
        return
    for signum in SIGNAL_NAMES:
        if signal.getsignal(signum) is not signal.SIG_IGN:  # `nohup`, `&`: stays ignored
            signal.signal(signum, _exit_now)


def _exit_now(signum: int, frame: object) -> None:
    os.write(2, f"propdyn: {signal_reason(signum)}; nothing was written\n".encode())
    hard_exit(exit_code_of(signum))


class Interrupted(Exception):
    """A signal during work that runs only Python (drawing a report, writing a table): raised
    by the handler of `raise_on_signals` at once."""

    def __init__(self, signum: int):
        super().__init__(signal_reason(signum))
        self.signum = signum
        self.exit_code = exit_code_of(signum)


@contextmanager
def raise_on_signals() -> Iterator[None]:
    """While inside: SIGINT and SIGTERM raise `Interrupted` where Python is (never around
    compiled code: a raise there can crash the process). A stop already requested raises
    at once; any error after a signal is the signal's. Main thread only (elsewhere: no-op)."""
    if _request is not None and _request.exit_code in (130, 143):
        raise Interrupted(_request.exit_code - 128)
    seen: list[int] = []

    def _raise(signum: int, frame: object) -> None:
        seen.append(signum)
        raise Interrupted(signum)

    with _handling(tuple(SIGNAL_NAMES), _raise):
        try:
            yield
        except Interrupted:
            raise
        except Exception as exc:
            # raised inside a callback from C code (matplotlib's Agg renderer iterating a
            # path, say), the Interrupted can come out as that library's own error
            # ("ValueError: Invalid bounding box"): after a signal, it is the signal's
            if seen:
                raise Interrupted(seen[0]) from exc
            raise


class OneShotCheck:
    """`check()` that raises a pending request once: for hooks the engine may call again
    while it is already ending the run (its fail path flushes the buffered samples)."""

    def __init__(self) -> None:
        self.raised = False

    def __call__(self, *args: object) -> None:
        if not self.raised and _request is not None:
            self.raised = True
            raise _request


# -- failure messages ----------------------------------------------------------------------------
_KIND_WORDS = (  # the first that matches; the exception's own text follows
    (RecursionError, "too deeply nested to handle"),
    (ZeroDivisionError, "a division by zero"),
    (OverflowError, "a number beyond the range of a double"),
    (FloatingPointError, "a non-finite number"),
    (MemoryError, "out of memory"),
    (NotImplementedError, "not supported by this version of propdyn"),
)
_OWN_SENTENCES = (ValueError, RuntimeError, ArithmeticError)  # the engine words these itself
INTERNAL_ERROR = "an internal error of propdyn (please report it with the output of --debug)"


def failure_sentence(exc: BaseException) -> str:
    """What a user reads when a run fails with `exc`: a sentence of the cause, never a Python
    class name or a traceback (those are kept in the failed result's `traceback`)."""
    if isinstance(exc, RunStopped):
        return exc.reason
    text = " ".join(str(exc).split())
    if isinstance(exc, OSError) and exc.strerror:
        text = f"{exc.strerror}" + (f": {exc.filename}" if exc.filename else "")
    for kind, words in _KIND_WORDS:
        if isinstance(exc, kind):
            return f"{words}: {text}" if text else words
    if isinstance(exc, (*_OWN_SENTENCES, OSError)) and text:
        return text
    return f"{INTERNAL_ERROR}: {text}" if text else INTERNAL_ERROR
