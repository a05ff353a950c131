"""Data access: pandas and xarray from the Python reader, and xarray's h5netcdf engine on the
file itself (time is an HDF5 dimension scale); units and integer counts in /summary."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from propdyn.engine.output import RunStats, SeriesSpec
from propdyn.results.hdf5 import HDF5Sink, read_result

pd = pytest.importorskip("pandas")
xr = pytest.importorskip("xarray")

LAYOUT = {"hub/mass": SeriesSpec((), "kg", "spacecraft mass"),
          "hub/omega_BN_B": SeriesSpec((3,), "rad/s"),
          "hub/inertia_C_B": SeriesSpec((3, 3), "kg m^2"),
          "tank/main/mass": SeriesSpec((), "kg")}


@pytest.fixture
def result_file(tmp_path):
    time = np.linspace(0.0, 5.0, 11)
    data = {"hub/mass": 100.0 - time, "hub/omega_BN_B": np.outer(time, [1.0, 2.0, 3.0]),
            "hub/inertia_C_B": np.arange(99.0).reshape(11, 3, 3), "tank/main/mass": 20.0 - time}
    path = tmp_path / "run.h5"
    sink = HDF5Sink(path, 'name = "t"\n', "0" * 64)
    sink.begin(LAYOUT)
    sink.append(time, data)
    sink.finish(RunStats(), {"final_mass": 95.0, "tanks_empty": 1.0, "detumble_time": 2.5})
    return path, time, data


def test_dataframe_of_a_group(result_file):
    path, time, data = result_file
    hub = read_result(path).to_dataframe("hub")
    assert hub.index.name == "time" and np.array_equal(hub.index, time)
    np.testing.assert_array_equal(hub["omega_BN_B_y"], data["hub/omega_BN_B"][:, 1])
    np.testing.assert_array_equal(hub["inertia_C_B_yz"], data["hub/inertia_C_B"][:, 1, 2])
    assert hub.attrs["units"]["mass"] == "kg" and "main/mass" not in hub
    with pytest.raises(KeyError, match="groups: hub, tank/main"):
        read_result(path).to_dataframe("pendulum")


def test_xarray_of_a_group(result_file):
    path, time, data = result_file
    ds = read_result(path).to_xarray("hub")
    assert ds["omega_BN_B"].dims == ("time", "component")
    assert ds["inertia_C_B"].dims == ("time", "row", "column")
    assert ds["mass"].attrs["units"] == "kg" and ds.attrs["final_mass"] == 95.0
    np.testing.assert_array_equal(ds["time"], time)


def test_h5netcdf_opens_each_group_with_a_time_coordinate(result_file):
    pytest.importorskip("h5netcdf")
    path, time, data = result_file
    tree = xr.open_datatree(path, engine="h5netcdf", phony_dims="sort")
    tank = tree["tank/main"].to_dataset()  # `time` inherited from the root group
    assert tank["mass"].dims == ("time",)
    np.testing.assert_array_equal(tank["time"], time)
    np.testing.assert_array_equal(tank["mass"], data["tank/main/mass"])
    hub = tree["hub"].to_dataset()
    assert hub["mass"].dims == ("time",)  # vectors and matrices: unlabelled (phony) dims
    assert hub["omega_BN_B"].shape == (len(time), 3)
    tree.close()


def test_summary_has_units_and_integer_counts(result_file):
    path, *_ = result_file
    with h5py.File(path) as handle:
        summary = handle["summary"]
        assert isinstance(summary.attrs["tanks_empty"], np.integer)
        assert isinstance(summary.attrs["final_mass"], np.floating)
        units = {key: str(value) for key, value in summary["units"].attrs.items()}
    assert units == {"final_mass": "kg", "tanks_empty": "count", "detumble_time": "s"}
    assert read_result(path).summary["tanks_empty"] == 1  # the reader still gives numbers
