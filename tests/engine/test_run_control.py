"""Run control in the engine (issue 14): every call into compiled stepping code returns after
bounded work, a stop request ends the run as failed with every sample so far, a stuck run
ends naming the cause; pausing never changes what is computed."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from builders import build, free_space, multi_tank_spacecraft
from propdyn import run_control
from propdyn.engine import simulate as sim
from propdyn.engine.output import MemorySink
from propdyn.engine.simulate import compile_model, simulate


@pytest.fixture(autouse=True)
def _no_pending_stop():
    run_control.reset()
    yield
    run_control.reset()


def long_coast(integrator: str = "dop853") -> dict:
    """A tumbling rigid body for 1e9 s with one sample every 1e8 s: without bounded calls
    the compiled loop would not return to Python for minutes. (RK4 at 0.5 s: 2e9 steps,
    within the schema's bound of 1e10 steps.)"""
    extra = {"step": 0.5} if integrator == "rk4" else {}
    doc = free_space(1e9, integrator=integrator, output_interval=1e8, **extra)
    doc["initial"]["attitude"]["omega_BN_B"] = [0.3, -0.2, 0.5]
    return doc


@pytest.mark.parametrize("integrator", ["dop853", "rk4"])
def test_stop_request_from_another_thread_fails_the_run_with_its_samples(integrator):
    model = compile_model(build(long_coast(integrator)))
    simulate(compile_model(build(free_space(1.0, integrator=integrator, step=0.1))))  # warm
    sink = MemorySink()
    timer = threading.Timer(0.3, run_control.request_stop, ("interrupted (SIGINT)", 130))
    t0 = time.perf_counter()
    timer.start()
    with pytest.raises(run_control.RunStopped) as stopped:
        simulate(model, sink)
    elapsed = time.perf_counter() - t0
    timer.join()
    assert stopped.value.exit_code == 130
    assert elapsed < 0.3 + 1.0  # honoured within 1 s of the request
    r = sink.result
    assert r.status == "failed"
    assert r.message.startswith("interrupted (SIGINT) at t = ")
    t_stop = float(r.message.split("t = ")[1].split()[0])
    assert 0.0 < t_stop < 1e9
    assert len(r.time) >= 1 and r.time[0] == 0.0  # every sample so far
    assert r.summary["final_time"] == r.time[-1]


@pytest.mark.parametrize("integrator", ["dop853", "rk4"])
def test_pausing_the_compiled_loop_changes_nothing(integrator, monkeypatch):
    """Resuming after a pause takes exactly the steps of an uninterrupted run."""
    doc = multi_tank_spacecraft(22.0, integrator=integrator,
                                **({"step": 0.01} if integrator == "rk4" else {}))
    whole = simulate(compile_model(build(doc)))
    monkeypatch.setattr(sim, "WORK_PER_CALL", 37)  # pause every few steps
    paused = simulate(compile_model(build(doc)))
    assert whole.status == paused.status == "complete"
    assert paused.stats.steps == whole.stats.steps
    assert paused.stats.rhs_evaluations == whole.stats.rhs_evaluations
    for name in ("hub/omega_BN_B", "hub/sigma_BN", "tank/sphere/mass",
                 "exhaust/angular_momentum_N"):
        np.testing.assert_array_equal(paused[name], whole[name])


def test_step_budget_ends_a_stuck_run_as_failed_naming_cause_and_time(monkeypatch):
    monkeypatch.setattr(sim, "MAX_STEPS", 50)
    monkeypatch.setattr(sim, "WORK_PER_CALL", 24)
    r = simulate(compile_model(build(long_coast())))
    assert r.status == "failed"
    assert "step budget exceeded (50 steps) at t = " in r.message
    assert len(r.time) >= 1


def test_state_names_cover_the_state_vector():
    model = compile_model(build(multi_tank_spacecraft(30.0)))
    names = model.layout.state_names()
    assert len(names) == model.layout.n_state
    assert names[model.layout.SIGMA.start + 2] == "hub/sigma_BN[2]"
    assert names[model.layout.tanks.start + 1] == "tank/grain/mass"
    assert names[model.layout.thruster_dv.start + 1] == "thruster/side/delta_v"
    assert len(set(names)) == len(names)


@pytest.mark.parametrize("integrator", ["dop853", "rk4"])
def test_progress_moves_during_a_long_coast_with_sparse_samples(integrator, monkeypatch):
    """One segment, two samples: the progress callback still hears of every bounded call,
    with the time reached, increasing (it used to hear only of segment ends: once)."""
    extra = {"step": 0.5} if integrator == "rk4" else {}
    doc = free_space(2000.0, integrator=integrator, output_interval=2000.0, **extra)
    doc["initial"]["attitude"]["omega_BN_B"] = [0.3, -0.2, 0.5]
    monkeypatch.setattr(sim, "WORK_PER_CALL", 400)
    told = []
    result = simulate(compile_model(build(doc)), progress=lambda t, end: told.append((t, end)))
    assert result.status == "complete" and len(result.time) == 2
    times = np.array([t for t, _ in told])
    steps, evals = result.stats.steps, result.stats.rhs_evaluations
    assert len(times) >= evals // 500 >= 8, (len(times), steps, evals)  # ~400 evals a call
    assert np.all(np.diff(times) >= 0.0) and np.count_nonzero(times < 2000.0) >= 7
    assert times[-1] == 2000.0 and {end for _, end in told} == {2000.0}


def test_an_error_after_a_signal_is_the_signals():
    """A signal's Interrupted raised inside a callback from C code can come out as that
    library's own error (matplotlib's Agg: "ValueError: Invalid bounding box"): inside
    raise_on_signals it is the signal's stop all the same, and any other error is kept."""
    import os
    import signal

    with pytest.raises(run_control.Interrupted) as caught:
        with run_control.raise_on_signals():
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(5.0)  # the handler raises here
            except run_control.Interrupted:
                raise ValueError("Invalid bounding box") from None  # as the C library does
    assert caught.value.exit_code == 143
    assert isinstance(caught.value.__cause__, ValueError)
    with pytest.raises(ValueError, match="not a signal"):
        with run_control.raise_on_signals():
            raise ValueError("not a signal")


def test_a_compile_interrupt_swallowed_by_a_callback_still_stops(monkeypatch):
    """The signal's CompileInterrupted raised inside one of LLVM's ctypes callbacks is
    swallowed there, and numba then fails with its own error: that error is the stop."""
    import os
    import signal

    def ctypes_like_callback():  # ctypes prints what a callback raises, and goes on
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)
        except BaseException:  # noqa: BLE001 - as ctypes does
            pass

    with pytest.raises(run_control.CompileInterrupted) as caught:
        with run_control.stop_on_signals(), \
                run_control.interruptible_compiles(lambda: True):
            monkeypatch.setattr(run_control, "_compiling", 1)  # inside a numba compilation
            ctypes_like_callback()
            raise RuntimeError("no compiled object yet for <Library 'fill_gas'>")
    assert "SIGTERM" in str(caught.value) and isinstance(caught.value.__cause__, RuntimeError)
    with pytest.raises(RuntimeError, match="not a signal"):  # no signal: the error stays
        with run_control.interruptible_compiles(lambda: True):
            raise RuntimeError("not a signal")


def test_after_an_interrupted_compile_llvmlite_finalizers_stay_quiet(monkeypatch):
    """The interrupt can land inside an llvmlite constructor; the half-built object's
    __del__ then fails whenever it is collected, after the run has stopped ("Exception
    ignored in ... 'OutputString' object has no attribute '_ptr'", seen in CI): that noise
    is not shown; any other unraisable exception still is, and without an interrupt the
    hook before is put back."""
    import os
    import signal
    import sys
    import types

    seen = []
    monkeypatch.setattr(sys, "unraisablehook", seen.append)
    llvmlite_del = types.FunctionType((lambda self: None).__code__, {"__name__": "x"}, "__del__")
    llvmlite_del.__module__ = "llvmlite.binding.ffi"
    other_del = types.FunctionType((lambda self: None).__code__, {"__name__": "x"}, "__del__")
    other_del.__module__ = "somewhere.else"

    def unraisable(where):
        error = AttributeError("'OutputString' object has no attribute '_ptr'")
        return types.SimpleNamespace(exc_type=AttributeError, exc_value=error,
                                     exc_traceback=None, err_msg=None, object=where)

    with pytest.raises(run_control.CompileInterrupted):
        with run_control.stop_on_signals(), \
                run_control.interruptible_compiles(lambda: True):
            monkeypatch.setattr(run_control, "_compiling", 1)  # inside a numba compilation
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)  # the handler raises here
    monkeypatch.setattr(run_control, "_compiling", 0)
    run_control.reset()
    sys.unraisablehook(unraisable(llvmlite_del))  # collected later: quiet
    assert seen == []
    sys.unraisablehook(unraisable(other_del))  # anything else: shown
    assert len(seen) == 1 and seen[0].object is other_del
    monkeypatch.setattr(sys, "unraisablehook", seen.append)
    with run_control.interruptible_compiles(lambda: True):
        pass
    assert sys.unraisablehook == seen.append  # no interrupt: the hook before is back


def _held_in_c(seconds: float) -> None:
    """The main thread in one C call that a signal does not end and that releases the GIL,
    as one of LLVM's long calls does (ctypes; glibc's system() waits through SIGTERM)."""
    import ctypes

    assert ctypes.CDLL(None).system(f"sleep {seconds}".encode()) == 0


def test_a_signal_while_a_c_call_holds_the_compile_ends_the_run_from_the_watchdog(monkeypatch):
    """Python runs the handler only when the C call returns (seconds later on a cold compile):
    the watchdog thread reads the signal from its pipe and ends the run within
    COMPILE_STOP_GRACE, with the signal's stop and exit code."""
    import os
    import signal

    ended, exits = [], []
    monkeypatch.setattr(run_control, "hard_exit", exits.append)  # (the real one: os._exit)
    threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
    started = time.monotonic()
    with pytest.raises(run_control.CompileInterrupted):
        with run_control.stop_on_signals(), \
                run_control.interruptible_compiles(
                    lambda: True, lambda stop: ended.append((time.monotonic(), stop))):
            monkeypatch.setattr(run_control, "_compiling", 1)  # inside a numba compilation
            _held_in_c(3)
    assert len(ended) == 1 and exits == [143]
    at, stop = ended[0]
    assert at - started < 0.2 + run_control.COMPILE_STOP_GRACE + 1.0  # not after the 3 s
    assert "SIGTERM" in stop.reason and stop.exit_code == 143


def test_the_watchdog_leaves_a_prompt_stop_and_a_run_with_samples_alone(monkeypatch):
    """The handler ran at once (the main thread in Python): the main thread ends the run.
    Samples taken: the signal only requests the stop (the engine's next check), whatever
    holds the main thread."""
    import os
    import signal

    ended = []
    monkeypatch.setattr(run_control, "hard_exit", lambda code: ended.append(code))
    with pytest.raises(run_control.CompileInterrupted):
        with run_control.stop_on_signals(), \
                run_control.interruptible_compiles(lambda: True, ended.append):
            monkeypatch.setattr(run_control, "_compiling", 1)
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5.0)  # the handler raises here
    time.sleep(run_control.COMPILE_STOP_GRACE + 0.2)
    assert ended == []
    run_control.reset()
    with run_control.stop_on_signals(), \
            run_control.interruptible_compiles(lambda: False, ended.append):
        monkeypatch.setattr(run_control, "_compiling", 1)
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGTERM)).start()
        _held_in_c(1)
        monkeypatch.setattr(run_control, "_compiling", 0)
    assert ended == [] and "SIGTERM" in run_control.stop_requested().reason
