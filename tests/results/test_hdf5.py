"""The HDF5 result file: contract layout, streaming, atomic rename, failure, validating reader."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from propdyn.engine.output import MemorySink, RunStats, SeriesSpec
from propdyn.results.hdf5 import (
    REQUIRED_ROOT_ATTRS, HDF5Sink, ResultFileError, open_result, read_result, temporary_path,
)

LAYOUT = {
    "hub/mass": SeriesSpec((), "kg", "whole spacecraft mass"),
    "hub/omega_BN_B": SeriesSpec((3,), "rad/s", "body rates"),
    "hub/inertia_C_B": SeriesSpec((3, 3), "kg m^2", "inertia about C"),
    "tank/main/mass": SeriesSpec((), "kg"),
}
TOML = 'format = 1\nname = "unit-test"\ndescription = "ünïcode kept exactly"\n'
STATS = RunStats(rhs_evaluations=1200, steps=100, rejected_steps=3, wall_seconds=0.25,
                 segments=2, events=["burn start", "burn end"])
SUMMARY = {"final_mass": 99.5, "propellant_used": 0.5}


def chunk(t0: float, rows: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    time = t0 + np.arange(rows) * 0.1
    data = {
        "hub/mass": 100.0 - time * 0.01,
        "hub/omega_BN_B": np.column_stack([np.sin(time), np.cos(time), time]),
        "hub/inertia_C_B": np.repeat(np.diag([1.0, 2.0, 3.0])[None], rows, axis=0),
        "tank/main/mass": 10.0 - time * 0.01,
    }
    return time, data


def stream(sinks, chunks=5, rows=40) -> None:
    for sink in sinks:
        sink.begin(LAYOUT)
    for k in range(chunks):
        time, data = chunk(k * rows * 0.1, rows)
        for sink in sinks:
            sink.append(time, data)


def written(tmp_path, name="run.h5", **kwargs) -> tuple[HDF5Sink, MemorySink]:
    sink, memory = HDF5Sink(tmp_path / name, TOML, "f" * 64, **kwargs), MemorySink()
    stream([sink, memory])
    return sink, memory


def test_round_trip_matches_memory_sink(tmp_path):
    sink, memory = written(tmp_path)
    sink.finish(STATS, SUMMARY)
    memory.finish(STATS, SUMMARY)
    stored, expected = read_result(tmp_path / "run.h5"), memory.result
    np.testing.assert_array_equal(stored.time, expected.time)
    assert list(stored.layout) == list(LAYOUT)  # the engine's order, not alphabetical
    assert stored.layout == LAYOUT
    for name in LAYOUT:
        np.testing.assert_array_equal(stored[name], expected[name])
    assert stored.stats == STATS
    assert stored.summary == SUMMARY
    assert (stored.status, stored.message) == ("complete", "")
    assert stored.scenario_toml == TOML


def test_root_attributes_are_the_contract(tmp_path):
    sink, _ = written(tmp_path, extra_attrs={"scenario_source": "builtin:x"})
    sink.finish(STATS, SUMMARY)
    with h5py.File(tmp_path / "run.h5") as f:
        assert set(REQUIRED_ROOT_ATTRS) <= set(f.attrs)
        assert f.attrs["format"] == 1
        assert f.attrs["status"] == "complete"
        assert f.attrs["scenario_sha256"] == "f" * 64
        assert f.attrs["scenario_source"] == "builtin:x"
        assert f.attrs["steps"] == 100 and f.attrs["wall_seconds"] == 0.25
        assert f.attrs["created_utc"].endswith("+00:00")
        assert dict(f["summary"].attrs) == SUMMARY


def test_every_dataset_has_units_and_time_first_axis(tmp_path):
    sink, _ = written(tmp_path)
    sink.finish(STATS, SUMMARY)
    with h5py.File(tmp_path / "run.h5") as f:
        n = f["time"].shape[0]
        assert n == 200 and f["time"].attrs["units"] == "s"
        for name, spec in LAYOUT.items():
            dataset = f[name]
            assert dataset.shape == (n, *spec.shape)
            assert dataset.attrs["units"] == spec.units
            assert dataset.attrs["description"] == spec.description
            assert dataset.chunks is not None and dataset.maxshape[0] is None
            assert dataset.compression == "gzip"


def test_samples_reach_the_disk_before_the_end(tmp_path):
    sink, _ = written(tmp_path, buffer_rows=50)  # 200 rows streamed in chunks of 40
    assert sink._file["time"].shape[0] >= 150  # memory holds at most one buffer
    assert sink._buffered < 50
    sink.finish(STATS, SUMMARY)


def test_written_under_a_temporary_name_then_renamed(tmp_path):
    final = tmp_path / "run.h5"
    sink, _ = written(tmp_path)
    temp = temporary_path(final)
    assert temp.name == f".run.partial-{os.getpid()}.h5" and temp.parent == tmp_path
    assert temp.exists() and not final.exists()
    sink.finish(STATS, SUMMARY)
    assert final.exists() and not temp.exists()
    assert sink.closed


def test_replaces_an_existing_file(tmp_path):
    (tmp_path / "run.h5").write_bytes(b"old content")
    sink, _ = written(tmp_path)
    sink.finish(STATS, SUMMARY)
    assert read_result(tmp_path / "run.h5").status == "complete"


def test_failed_run_keeps_its_data_and_says_failed(tmp_path):
    sink, _ = written(tmp_path)
    sink.fail("step size underflow at t=12.3", STATS, {"final_mass": 99.9})
    path = tmp_path / "run.h5"
    assert path.exists() and not temporary_path(path).exists()
    with pytest.raises(ResultFileError, match="status is 'failed'.*step size underflow"):
        read_result(path)
    stored = read_result(path, allow_failed=True)
    assert (stored.status, stored.message) == ("failed", "step size underflow at t=12.3")
    assert stored.time.shape == (200,) and stored["hub/omega_BN_B"].shape == (200, 3)
    assert stored.summary == {"final_mass": 99.9}


def test_fail_before_begin_still_leaves_a_failed_file(tmp_path):
    sink = HDF5Sink(tmp_path / "run.h5", TOML, "0" * 64)
    sink.fail("compile error", RunStats(), {})
    stored = read_result(tmp_path / "run.h5", allow_failed=True)
    assert stored.status == "failed" and stored.time.shape == (0,)


def test_closing_twice_is_an_error(tmp_path):
    sink, _ = written(tmp_path)
    sink.finish(STATS, SUMMARY)
    with pytest.raises(RuntimeError, match="already closed"):
        sink.fail("late", STATS, SUMMARY)


def test_bad_chunks_are_refused_by_name(tmp_path):
    sink = HDF5Sink(tmp_path / "run.h5", TOML, "0" * 64)
    sink.begin(LAYOUT)
    time, data = chunk(0.0, 4)
    with pytest.raises(ValueError, match="hub/omega_BN_B.*shape"):
        sink.append(time, {**data, "hub/omega_BN_B": np.zeros((4, 2))})
    with pytest.raises(ValueError, match="lacks series 'tank/main/mass'"):
        sink.append(time, {k: v for k, v in data.items() if k != "tank/main/mass"})
    sink.fail("test", RunStats(), {})


def test_large_scenario_text_survives(tmp_path):
    toml = TOML + "# padding\n" * 20000  # > 64 KiB, the compact attribute limit
    sink = HDF5Sink(tmp_path / "run.h5", toml, "0" * 64)
    stream([sink])
    sink.finish(STATS, SUMMARY)
    assert read_result(tmp_path / "run.h5").scenario_toml == toml


def test_open_result_reads_dataset_by_dataset(tmp_path):
    sink, _ = written(tmp_path)
    sink.finish(STATS, SUMMARY)
    with open_result(tmp_path / "run.h5") as stored:
        assert stored.length() == 200
        assert stored.read("hub/mass", slice(0, 3)).shape == (3,)


# -- unusable files -------------------------------------------------------------------------
def complete_file(tmp_path):
    sink, _ = written(tmp_path)
    sink.finish(STATS, SUMMARY)
    return tmp_path / "run.h5"


def assert_refused(path, reason):
    with pytest.raises(ResultFileError, match=reason) as info:
        read_result(path)
    assert str(path) in str(info.value)


def test_missing_file(tmp_path):
    assert_refused(tmp_path / "nope.h5", "no such file")


def test_directory(tmp_path):
    assert_refused(tmp_path, "directory")


def test_not_hdf5(tmp_path):
    path = tmp_path / "notes.h5"
    path.write_text("hello, I am not a result\n")
    assert_refused(path, "not an HDF5 file")


@pytest.mark.parametrize("keep", [0.1, 0.5, 0.9])
def test_truncated(tmp_path, keep):
    path = complete_file(tmp_path)
    raw = path.read_bytes()
    path.write_bytes(raw[: int(len(raw) * keep)])
    assert_refused(path, "truncated or corrupt")


def test_corrupt_data_chunk_is_detected(tmp_path):
    path = complete_file(tmp_path)
    with h5py.File(path) as f:
        offset = f["hub/omega_BN_B"].id.get_chunk_info(0).byte_offset
    raw = bytearray(path.read_bytes())
    raw[offset + 10: offset + 40] = bytes(30)
    path.write_bytes(bytes(raw))
    assert_refused(path, "cannot read dataset /hub/omega_BN_B")


def test_random_damage_never_escapes_as_another_exception(tmp_path):
    raw = complete_file(tmp_path).read_bytes()
    rng = np.random.default_rng(7)
    damaged = tmp_path / "damaged.h5"
    for _ in range(60):
        pos = int(rng.integers(0, len(raw) - 32))
        damaged.write_bytes(raw[:pos] + rng.bytes(32) + raw[pos + 32:])
        try:
            read_result(damaged)
        except ResultFileError:
            pass


def test_hdf5_that_is_not_a_result(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["x"] = np.zeros(3)
    assert_refused(path, "not a propdyn result file: missing root attribute")


def test_future_format_is_refused(tmp_path):
    path = complete_file(tmp_path)
    with h5py.File(path, "a") as f:
        f.attrs["format"] = 2
    assert_refused(path, "unsupported result format 2")


def test_dataset_without_units_is_refused(tmp_path):
    path = complete_file(tmp_path)
    with h5py.File(path, "a") as f:
        del f["hub/mass"].attrs["units"]
    assert_refused(path, "/hub/mass has no 'units'")


def test_series_not_on_the_time_axis_is_refused(tmp_path):
    path = complete_file(tmp_path)
    with h5py.File(path, "a") as f:
        f["hub/extra"] = np.zeros((7, 3))
        f["hub/extra"].attrs["units"] = "m"
    assert_refused(path, "/hub/extra has shape")


def test_leftover_running_file_is_refused(tmp_path):
    path = complete_file(tmp_path)
    with h5py.File(path, "a") as f:
        f.attrs["status"] = "running"
    assert_refused(path, "status is 'running'")
    with pytest.raises(ResultFileError):
        read_result(path, allow_failed=True)


def test_a_non_finite_sample_ends_the_run_failed_naming_the_dataset(tmp_path):
    """A complete result never holds nan or inf: the writer keeps the samples before the
    first non-finite one and closes the file failed, naming the dataset and the time."""
    from propdyn.results.hdf5 import NonFiniteSample

    layout = {"hub/r_BN_N": SeriesSpec((3,), "m"), "hub/mass": SeriesSpec((), "kg")}
    sink = HDF5Sink(tmp_path / "nf.h5", 'name = "x"\n', "0" * 64)
    sink.refuse_non_finite = True  # as the CLI's runs and the campaign's set it
    sink.begin(layout)
    time = np.arange(10.0)
    r = np.ones((10, 3))
    r[7, 1] = np.inf
    sink.append(time[:5], {"hub/r_BN_N": r[:5], "hub/mass": np.ones(5)})
    with pytest.raises(NonFiniteSample):
        sink.append(time[5:], {"hub/r_BN_N": r[5:], "hub/mass": np.ones(5)})
    sink.append(time[5:], {"hub/r_BN_N": r[5:], "hub/mass": np.ones(5)})  # ignored now
    sink.finish(RunStats(), {})  # what an engine that did not notice would do
    stored = read_result(tmp_path / "nf.h5", allow_failed=True)
    assert stored.status == "failed"
    assert "/hub/r_BN_N at t = 7" in stored.message
    np.testing.assert_array_equal(stored.time, np.arange(7.0))
    assert np.isfinite(stored.series["hub/r_BN_N"]).all()


@pytest.mark.parametrize("error, sentence", [
    (ZeroDivisionError("singular mass matrix"), "a division by zero: singular mass matrix"),
    (NotImplementedError("a torque-free pendulum"),
     "not supported by this version of propdyn: a torque-free pendulum"),
    (RuntimeError("integrator step became too small at t = 3 s"),
     "integrator step became too small at t = 3 s"),
    (KeyError("hub"), "an internal error of propdyn (please report it with the output of "
                      "--debug): 'hub'"),
])
def test_an_engine_error_is_stored_as_a_sentence_with_its_traceback(tmp_path, error, sentence):
    """The engine fails a run with `f"{type(exc).__name__}: {exc}"` while handling exc: the
    file says what happened in words, and keeps the traceback for a bug report."""
    sink, _ = written(tmp_path)
    try:
        raise error
    except Exception as exc:
        sink.fail(f"{type(exc).__name__}: {exc}", STATS, {})
    stored = read_result(tmp_path / "run.h5", allow_failed=True)
    assert stored.message == sentence
    assert type(error).__name__ not in stored.message
    assert type(error).__name__ in stored.attrs["traceback"]
    assert "test_an_engine_error_is_stored" in stored.attrs["traceback"]  # where it came from


def test_a_stop_request_says_when_and_keeps_no_traceback(tmp_path):
    from propdyn.run_control import RunStopped

    sink, _ = written(tmp_path)  # 200 samples, the last at t = 19.9 s
    try:
        raise RunStopped("interrupted by SIGINT (Ctrl-C)", 130)
    except RunStopped as stop:
        sink.fail(f"RunStopped: {stop}", STATS, {})
    stored = read_result(tmp_path / "run.h5", allow_failed=True)
    assert stored.message == "interrupted by SIGINT (Ctrl-C) at t = 19.9 s"
    assert "traceback" not in stored.attrs
    early = HDF5Sink(tmp_path / "early.h5", TOML, "0" * 64)
    early.begin(LAYOUT)
    try:
        raise RunStopped("terminated by SIGTERM", 143)
    except RunStopped as stop:
        early.fail(f"RunStopped: {stop}", STATS, {})
    assert read_result(tmp_path / "early.h5", allow_failed=True).message == \
        "terminated by SIGTERM before the first sample"


def test_a_non_finite_first_sample_leaves_a_failed_result_without_samples(tmp_path):
    """The first sample of the run is already non-finite: nothing is written, the file is
    closed failed naming the dataset (the writer used to fail on the empty block)."""
    from propdyn.results.hdf5 import NonFiniteSample

    sink = HDF5Sink(tmp_path / "nf0.h5", 'name = "x"\n', "0" * 64)
    sink.refuse_non_finite = True
    sink.begin({"hub/mass": SeriesSpec((), "kg")})
    with pytest.raises(NonFiniteSample):
        sink.append(np.arange(3.0), {"hub/mass": np.array([np.nan, 1.0, 1.0])})
    sink.fail("the run failed", RunStats(), {})
    stored = read_result(tmp_path / "nf0.h5", allow_failed=True)
    assert stored.status == "failed" and "/hub/mass at t = 0" in stored.message
    assert stored.time.size == 0
