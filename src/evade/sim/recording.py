"""The recorded series of a closed-loop run, declared once with their shapes and units.

:data:`SERIES` is the one declaration. From it come:

* :class:`Recorder`, the preallocated arrays the compiled loop fills, and
  :class:`RecorderRef`, the same arrays behind one reference as the kernels get them
  (:func:`recorder_ref`);
* :func:`allocate_recorder`, which sizes them for a run;
* :func:`host_view`, one host's arrays trimmed to the steps flown (the
  fields of :class:`~evade.sim.simulator.SimulationResult`);
* :func:`step_table`, the per-period table written as ``timeseries.parquet``
  (column names carry the unit: ``x_m``, ``vx_m_s``, ``solve_time_s``).

Dimensions: ``H`` hosts, ``S`` control periods (``S1`` = S + 1 samples),
``I`` intruders per host (the other hosts, then the bogeys), ``B`` bogeys,
``N`` horizon (``N1`` = N + 1), ``n`` planning states, ``m`` inputs, ``np``
plant states, ``P`` recorded plans (S when plans are recorded, else 0).
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba.experimental import structref

from .._jit import RecordRefType, kernel


@dataclass(frozen=True)
class Series:
    """One recorded series: its name, dimensions, element type, unit and meaning."""

    name: str
    dims: tuple[str, ...]
    dtype: type
    unit: str  # SI unit of the values; "state" / "input": the model's own units per component
    doc: str
    table: bool = True  # a column (or one per component) of the per-period table


SERIES: tuple[Series, ...] = (
    Series("time", ("S1",), np.float64, "s", "sample time"),
    Series("plant_state", ("H", "S1", "np"), np.float64, "plant", "plant state", table=False),
    Series("measured", ("H", "S1", "n"), np.float64, "state",
           "plant output in planning coordinates (eq. 2)"),
    Series("command", ("H", "S", "m"), np.float64, "input", "input sent to the plant (eq. 7)"),
    Series("planned_input", ("H", "S", "m"), np.float64, "input", "u* tracked this period"),
    Series("mode", ("H", "S"), np.int8, "1", "supervisor mode (0 NORMAL, 1 EVASION)"),
    Series("critical", ("H", "S"), np.bool_, "1",
           "the critical flag: the plan enters the protected volume (daa), or the predicted "
           "separation is below sigma_a (paper)"),
    Series("alert", ("H", "S"), np.int8, "1",
           "strategy alert level (0 none, 1 advisory, 2 resolving, 3 recovering)"),
    Series("tie_break", ("H", "S"), np.bool_, "1", "the right-of-way rule acted"),
    Series("predicted_separation", ("H", "S"), np.float64, "m",
           "previous plan vs the predictions (what the supervisor sees)"),
    Series("plan_separation", ("H", "S"), np.float64, "m",
           "the new plan vs the undisplaced predictions"),
    Series("bogey_position", ("S1", "B", 3), np.float64, "m", "true bogey positions"),
    Series("separation", ("H", "S1", "I"), np.float64, "m", "true 3-D distance to each intruder"),
    Series("detected", ("H", "S", "I"), np.bool_, "1", "the sensor saw the intruder"),
    Series("tracked", ("H", "S", "I"), np.bool_, "1", "the intruder had a track"),
    Series("course_deviation", ("H", "S1"), np.float64, "m", "distance to the original route"),
    Series("iterations", ("H", "S"), np.int32, "1", "solver iterations"),
    Series("solver_status", ("H", "S"), np.int8, "1", "solver status code"),
    Series("plan_cost", ("H", "S"), np.float64, "1", "V of eq. (4) of the plan"),
    Series("solve_time", ("H", "S"), np.float64, "s", "wall time inside the solver"),
    Series("strategy_time", ("H", "S"), np.float64, "s",
           "wall time of the whole strategy block (solver included)"),
    Series("fallback", ("H", "S"), np.bool_, "1",
           "the plan was not usable (non-finite) and the previous one, shifted, was flown"),
    Series("plan_received", ("H", "S"), np.bool_, "1", "a new plan reached the vehicle"),
    Series("step_time", ("S",), np.float64, "s", "wall time of the whole period, all hosts"),
    Series("plans", ("H", "P", "N1", 3), np.float64, "m", "planned positions", table=False),
    Series("plan_inputs", ("H", "P", "N", "m"), np.float64, "input", "planned inputs u*",
           table=False),
    Series("plan_start", ("H", "P", "n"), np.float64, "state", "initial state of each plan",
           table=False),
    Series("plan_reference", ("H", "P", "N1", "n"), np.float64, "state",
           "x_ref each plan tracked", table=False),
    Series("predicted", ("H", "P", "I", "N1", 5), np.float64, "m",
           "intruder predictions the plan used: x, y, z and their 1-sigma horizontal and "
           "vertical spreads", table=False),
)
"""Every recorded series (module doc)."""

BY_NAME = {s.name: s for s in SERIES}

Recorder = namedtuple("Recorder", [s.name for s in SERIES])
Recorder.__doc__ = "Preallocated arrays of one run, one field per :data:`SERIES` entry."

_TIME_DIMS = {"S", "S1", "P"}


def dimensions(*, hosts: int, steps: int, intruders: int, bogeys: int, horizon: int,
               states: int, inputs: int, plant_states: int, record_plans: bool) -> dict:
    """The size of every dimension symbol of :data:`SERIES`."""
    return {"H": hosts, "S": steps, "S1": steps + 1, "I": intruders, "B": bogeys,
            "N": horizon, "N1": horizon + 1, "n": states, "m": inputs, "np": plant_states,
            "P": steps if record_plans else 0}


def recorder_bytes(sizes: dict) -> int:
    """Memory [bytes] a :class:`Recorder` of these dimensions needs."""
    total = 0
    for series in SERIES:
        count = 1
        for d in series.dims:
            count *= d if isinstance(d, int) else sizes[d]
        total += count * np.dtype(series.dtype).itemsize
    return total


def allocate_recorder(sizes: dict) -> Recorder:
    """A zeroed :class:`Recorder` for the dimensions ``sizes`` (:func:`dimensions`)."""
    arrays = {}
    for series in SERIES:
        shape = tuple(d if isinstance(d, int) else sizes[d] for d in series.dims)
        arrays[series.name] = np.zeros(shape, dtype=series.dtype)
    return Recorder(**arrays)


@structref.register
class RecorderRefType(RecordRefType):
    """numba type of :class:`RecorderRef`."""


class RecorderRef(structref.StructRefProxy):
    """A :class:`Recorder`'s arrays behind one reference: numba passes a namedtuple by
    value and counts a reference to each of its arrays on every call."""


structref.define_proxy(RecorderRef, RecorderRefType, list(Recorder._fields))


@kernel
def _new_recorder_ref(fields):
    return RecorderRef(*fields)


def recorder_ref(rec: Recorder) -> RecorderRef:
    """The :class:`RecorderRef` of ``rec`` (its arrays shared, not copied)."""
    return _new_recorder_ref(tuple(rec))


def host_view(rec: Recorder, host: int, steps: int) -> dict:
    """Host ``host``'s arrays, trimmed to ``steps`` periods flown: {series name: array}.

    Series without a host axis (time, bogey positions, step times) are trimmed only.
    """
    out = {}
    for series in SERIES:
        array = getattr(rec, series.name)
        dims = series.dims
        if dims and dims[0] == "H":
            array = array[host]
            dims = dims[1:]
        if dims and dims[0] in _TIME_DIMS:
            end = steps + 1 if dims[0] == "S1" else steps
            array = array[:end]
        out[series.name] = array
    return out


_SUFFIX = {"m": "_m", "s": "_s", "m/s": "_m_s", "m/s^2": "_m_s2", "rad": "_rad",
           "rad/s": "_rad_s", "1": "", "m^2/s^3": "_m2_s3"}


def column_suffix(unit: str) -> str:
    """The column-name suffix of ``unit`` (``"m/s"`` -> ``"_m_s"``)."""
    return _SUFFIX.get(unit, "_" + unit.replace("/", "_").replace("^", ""))


def step_table(arrays: dict, model, mode_names: dict, intruder_label: str = "bogey"):
    """The per-period table (``pyarrow.Table``, one row per control period).

    ``arrays``: one host's series (:func:`host_view`); ``model``: its planning
    model (state and input names and units); ``mode_names``: mode code -> name.
    Every series marked ``table`` becomes one column, or one per component
    (states and inputs by the model's names, intruders as ``<label><j>_``).
    Samples (S+1) are cut to the S periods.
    """
    import pyarrow as pa

    steps = len(arrays["step_time"])
    columns = {}
    state_columns = [f"{name}{column_suffix(unit)}" for name, unit in
                     zip(model.state_names, model.state_units, strict=True)]
    input_columns = [f"{name}{column_suffix(unit)}" for name, unit in
                     zip(model.input_names, model.input_units, strict=True)]
    for series in SERIES:
        if not series.table:
            continue
        array = arrays[series.name][:steps]
        dims = [d for d in series.dims if d not in ("H",)][1:]
        if series.name == "mode":
            columns["mode"] = np.array([mode_names[int(v)] for v in array])
            continue
        if not dims:
            columns[f"{series.name}{column_suffix(series.unit)}"] = array
        elif dims == ["n"]:
            for j, column in enumerate(state_columns):
                columns[column] = array[:, j]
        elif dims == ["m"]:
            tail = {"command": "", "planned_input": "_planned"}.get(series.name,
                                                                     f"_{series.name}")
            for j, column in enumerate(input_columns):
                columns[f"{column}{tail}"] = array[:, j]
        elif dims in (["I"], ["B", 3]):
            for j in range(array.shape[1]):
                if dims == ["I"]:
                    name = f"{intruder_label}{j}_{series.name}{column_suffix(series.unit)}"
                    columns[name] = array[:, j]
                else:
                    for a, axis in enumerate("xyz"):
                        columns[f"{intruder_label}{j}_{axis}{column_suffix(series.unit)}"] = \
                            array[:, j, a]
        else:  # pragma: no cover - a new series shape needs a column rule here
            raise ValueError(f"no table columns for series {series.name} {series.dims}")
    return pa.table(columns)
