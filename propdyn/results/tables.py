"""A result as pandas and xarray objects (optional extras: `pip install propdyn[data]`).

    from propdyn.results.hdf5 import read_result
    hub = read_result("run.h5").to_dataframe("hub")      # index time [s], r_BN_N_x, ...
    ds = read_result("run.h5").to_xarray("tank/main")    # dims (time,), units in attrs

Columns of `to_dataframe`: one per scalar series, one per component of a vector
(`<name>_x`, `_y`, `_z`) and of a matrix (`<name>_xx`, `_xy`, ...); the units are in
`DataFrame.attrs["units"]`. `to_xarray` keeps vectors and matrices whole, with dimensions
(`time`, `component`) and (`time`, `row`, `column`), `time` a coordinate [s], each variable's
`units` and `description` as attributes, and the key figures in `Dataset.attrs`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from propdyn.engine.output import Result

if TYPE_CHECKING:  # optional dependencies
    import pandas
    import xarray

COMPONENTS = ("x", "y", "z")
EXTRA = "install the optional extra: pip install 'propdyn[data]'"


def _require(module: str):
    try:
        return __import__(module)
    except ImportError as exc:
        raise ImportError(f"{module} is needed for this ({EXTRA})") from exc


def series_in(result: Result, group: str | None) -> dict[str, str]:
    """{column stem: series name} of the series below `group` ("hub", "tank/main"; None: all,
    named by their full path)."""
    if group is None:
        return {name: name for name in result.layout}
    prefix = group.strip("/") + "/"
    found = {name[len(prefix):]: name for name in result.layout if name.startswith(prefix)}
    if not found:
        groups = sorted({name.rpartition("/")[0] for name in result.layout})
        raise KeyError(f"no series in group {group!r}; groups: {', '.join(groups)}")
    return found


def to_dataframe(result: Result, group: str | None = None) -> pandas.DataFrame:
    """One row per sample, indexed by time [s]; see the module docstring for the columns."""
    pd = _require("pandas")
    columns: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for stem, name in series_in(result, group).items():
        values = np.asarray(result[name])
        flat = values.reshape(len(values), -1)
        if values.ndim == 1:
            labels = [stem]
        elif values.ndim == 2:
            labels = [f"{stem}_{COMPONENTS[k] if values.shape[1] == 3 else k}"
                      for k in range(values.shape[1])]
        else:
            labels = [f"{stem}_{COMPONENTS[i]}{COMPONENTS[j]}" for i in range(3) for j in range(3)]
        for k, label in enumerate(labels):
            columns[label] = flat[:, k]
            units[label] = result.units(name)
    frame = pd.DataFrame(columns, index=pd.Index(np.asarray(result.time), name="time"))
    frame.attrs["units"] = units
    return frame


def to_xarray(result: Result, group: str | None = None) -> xarray.Dataset:
    """The series below `group` as one Dataset on the `time` coordinate."""
    xr = _require("xarray")
    variables = {}
    for stem, name in series_in(result, group).items():
        values = np.asarray(result[name])
        dims = ("time", "component", "row", "column")[: values.ndim] if values.ndim <= 2 else \
            ("time", "row", "column")
        spec = result.layout[name]
        variables[stem] = (dims, values, {"units": spec.units, "description": spec.description})
    coords = {"time": ("time", np.asarray(result.time), {"units": "s"})}
    return xr.Dataset(variables, coords=coords, attrs=dict(result.summary))
