"""MIT Lincoln Laboratory's uncorrelated Bayesian-network encounter models.

Reader, sampler, track builder and encounter placement for the six uncorrelated
models shipped in ``evade/data/encounter_models`` (BSD-2-Clause, see ``NOTICE.md``
there; citation DOI 10.5281/zenodo.3827100). "FORMAT.md" below is the format's
description, ``docs/encounter_model_format.md`` in the repository:

============  ===========================  ===============================================
name          file                         airspace users
============  ===========================  ===============================================
paraglider    paraglider_v1.txt            paragliders
paramotor     paramotor_v1.txt             paramotors
glider        glider_v1.txt                gliders
balloon       balloon_v1.txt               hot-air balloons (L and hdot only)
skydiving     skydiving_v1.txt             skydivers
vfr           uncor_1200code_v2p1.txt      1200-code VFR aircraft (500-18000 ft AGL)
============  ===========================  ===============================================

Pipeline
--------
1. :func:`load_model` parses a parameter file into an :class:`EncounterModel`:
   two Bayesian networks (initial and transition) with their count tables,
   the bin edges of every variable and the per-step resample rates.
2. :func:`sample_bins` draws the initial network in a stable topological order,
   then the transition network step by step (1 s steps), with the Dirichlet
   prior ``alpha`` (0 by default, as the reference). Compiled with numba; the
   random numbers come from the caller's ``numpy.random.Generator``.
3. :func:`dediscretize` turns bins into continuous values (uniform within a
   bin, exactly 0 in a zero bin, the bin index for a categorical variable; a
   value is kept while its bin is unchanged unless a resample event happens).
4. :func:`integrate_tracks` integrates the values with the reference's Euler
   kinematics and drops tracks that break the dynamic limits
   (:func:`dynamic_limits`), then converts them to evade's frame.
5. :func:`sample_intruder` places one track against a host at a sampled
   time, horizontal and vertical miss distance of closest approach
   (:func:`sample_encounter_geometry`, :func:`sample_course`,
   :func:`place_intruder`).

Variables and units (native units of the files; 1-based bins)
-------------------------------------------------------------
=========  ===================  ================  ==========================
short      label in the file    meaning           unit
=========  ===================  ================  ==========================
L          ``L``                altitude layer    ft AGL (start altitude)
v          ``v``                airspeed          kt
vdot       ``\\dot v``           acceleration      kt/s
hdot       ``\\dot h``           vertical rate     ft/min
psidot     ``\\dot \\psi``        turn rate         deg/s (> 0 is a right turn)
G, A       ``G``, ``A``         domain, airspace  categorical index (vfr only)
=========  ===================  ================  ==========================

L and v (and G, A) are *static*: they are parents in the transition network
and keep their initial bins for the whole track.

Kinematics (the reference's ``sample2track``, dt = 1 s, feet)
-------------------------------------------------------------
Start ``x = y = 0`` (x north, y east), ``z`` = the L value [ft],
``V = v * 1.68781`` [ft/s], ``psi = 0`` (clockwise from north). For
``k = 0 .. T-1``: ``x += V cos psi``, ``y += V sin psi`` (the old V and psi),
then ``z += hdot_k / 60``, ``V += vdot_k * 1.68781``, ``psi += psidot_k``. A
sample of T steps gives T + 1 points, at t = 0 .. T s. Only the initial v is
used (as the reference). The result is converted to ENU metres (east = y,
north = x, up = z). ``velocity[k]`` is the constant velocity of the Euler step
from point k to k + 1 (``velocity[T]`` uses V and psi at T and the last
vertical rate), so linear interpolation of the positions between the 1-s
points reproduces the kinematics exactly.

Dynamic limits (the reference's ``getDynamicLimits``)
-----------------------------------------------------
The speed runs from the upper edge of the v bin where the cumulative v
marginal (row sums of v's count table) reaches 1 % to the upper edge of the
bin where it reaches 99 %; for non-rotorcraft the lower limit is floored at
30 ft/s. The vertical-rate limit is the larger absolute upper edge of the hdot
bins at 1 % and 99 %. A track is *dropped* (not redrawn, and counted) if its
speed leaves ``[V_min, V_max]`` at any point, if ``|hdot|`` exceeds the limit
at any step, or (``check_ground``) if it goes below 0 ft. The reference
applies the marginal recipe to the models without G/A; it is applied to vfr
too here (a choice: FORMAT.md does not describe vfr's limits). The check of
``UncorEncounterModel.sample`` (``V > |hdot|``) is not applied: in these
kinematics V is the horizontal speed.

The limits drop many tracks, as in the reference: of 40-s tracks about 75 % of
paragliders, 80 % of skydivers and 50 % of paramotors (mostly the 30 ft/s
floor: P(v < 17.8 kt) is about 0.55 for paragliders), under 10 % of gliders,
balloons and vfr. The kept tracks are therefore biased towards the faster aircraft of
each model; this is the reference's behaviour.

Balloon drift (chosen)
----------------------
``balloon_v1.txt`` has only L and hdot. **Chosen:** a balloon drifts with a
constant horizontal wind, speed uniform in ``[0.5, 5.0]`` m/s (hot-air
balloons fly in light winds, below about 10 kt) and direction uniform
(:func:`sample_balloon_drift`); its horizontal velocity is that drift for the
whole track. There are no speed limits for it (no v); the vertical-rate limit
comes from its hdot marginal as above.

Encounter placement (FORMAT.md section 5, the simple recipe)
------------------------------------------------------------
The host is assumed to fly straight at constant velocity when unavoided (the
campaign host does). :func:`sample_encounter_geometry` draws, with the
defaults of :class:`ModelEncounterDistribution`:

==========================  ===================================================
t_ca                        uniform [15, 25] s after the start
horizontal miss HMD         uniform [0, 30.48] m (100 ft = 2 x sNMAC's 50 ft)
side s                      +1 or -1 with probability 1/2 each
vertical miss VMD           uniform [-9.144, 9.144] m (30 ft = 2 x sNMAC's 15 ft),
                            redrawn while the intruder would be below 0 AGL at t_ca
intruder course at t_ca     weighted by the relative speed ``|v_i - v_o|`` (the
                            rate of encounters in a uniform traffic density;
                            :func:`sample_course`), or uniform
track length                t_ca + 15 s after the closest approach
==========================  ===================================================

With these ranges P(HMD < 15.24 m) = 0.5 and P(|VMD| < 4.57 m) = 0.5, so
about a quarter of the unequipped encounters are sNMACs at t_ca and the rest
are not. Measured against a host at 30 m AGL flying 3 m/s (200 encounters per
model, closest approach to the straight host): 20-35 % sNMAC and 6-10 % within
the paper's 5 m collision distance, depending on the model.

The altitude layer L is conditioned on the host's altitude band: it is preset
to the layer containing ``z_o(t_ca) + VMD`` (clamped into the model's layers;
a layer of zero probability is replaced by the nearest lower one with
positive probability), and the variables above L in the network (vfr's G and
A) are drawn from their exact posterior given L (:func:`condition_preset`).
For a small UAS at 10-120 m AGL this is layer 1 of every model; for vfr,
whose first layer starts at 500 ft, it is that first layer (the model is not
representative below 500 ft).

:func:`place_intruder` rotates the track about its own t_ca point so that its
course at t_ca is the drawn course, moves it horizontally so that
``P_i(t_ca) = P_o(t_ca) + s HMD n`` with ``n = (-w_y, w_x) / |w|`` and
``w = v_i - v_o`` (horizontal, at t_ca; s = +1 puts the intruder on the left of
``w``), and shifts it vertically so that ``z_i(t_ca) = z_o(t_ca) + VMD``. A
candidate track is rejected if it goes below 0 AGL anywhere or starts nearer
than ``min_start_range_m`` (20 m) to the host; the geometry is kept and another
track (and course) is drawn, so the geometry keeps exactly its documented
distribution. (After ``max_batches`` batches of candidates without success the
geometry is redrawn; this is counted.)

What the models do not cover: correlated encounters (both aircraft reacting
to each other or to ATC) and other small UAS as intruders; no model gives a
traffic density.
"""

from __future__ import annotations

import functools
import itertools
import logging
import math
import os
import time as _time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .._jit import inline_kernel, kernel
from ..errors import ConfigError, EvadeError, close_key_hint
from ..frames import FEET

logger = logging.getLogger(__name__)

MODEL_FILES = {
    "paraglider": "paraglider_v1.txt",
    "paramotor": "paramotor_v1.txt",
    "glider": "glider_v1.txt",
    "balloon": "balloon_v1.txt",
    "skydiving": "skydiving_v1.txt",
    "vfr": "uncor_1200code_v2p1.txt",
}
"""Model name -> file in ``evade/data/encounter_models``."""

MODEL_NAMES = tuple(MODEL_FILES)

KNOT_IN_FEET_PER_SECOND = 1.68781
"""The reference's kt -> ft/s factor (used for v, vdot and the speed limits)."""
MIN_SPEED_NON_ROTORCRAFT_FT_S = 30.0
"""Speed floor of ``getDynamicLimits`` for non-rotorcraft [ft/s]."""
LIMIT_QUANTILES = (0.01, 0.99)
"""Cumulative marginal levels of ``getDynamicLimits``."""

UNITS = {"L": "ft", "v": "kt", "vdot": "kt_s", "hdot": "ft_min", "psidot": "deg_s",
         "G": "index", "A": "index"}
"""Native unit of each variable (short name)."""

_SHORT_NAMES = {"L": "L", "v": "v", "\\dot v": "vdot", "\\dot h": "hdot",
                "\\dot \\psi": "psidot", "G": "G", "A": "A"}

_SECTIONS = ("labels_initial", "G_initial", "r_initial", "N_initial", "labels_transition",
             "G_transition", "r_transition", "N_transition", "boundaries", "resample_rates")

MAX_POSTERIOR_STATES = 1_000_000
"""Cap on the enumerated ancestor states of :func:`condition_preset`."""


# --------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class BayesianNetwork:
    """One network of a model (the initial or the transition network).

    Attributes
    ----------
    labels : tuple of str, (m,)
        Variable names as in the file (quotes removed).
    graph : ndarray of bool, (m, m)
        ``graph[p, c]`` is True for an edge p -> c (row = parent, column = child).
    cardinalities : ndarray of int64, (m,)
        Number of bins r_i of each variable.
    parents : tuple of ndarray of int64
        Parents of each variable in ascending index (the order of the column index).
    counts : tuple of (ndarray of int64, (r_i, q_i)) or None
        Count table of each variable (``counts[i][k, j]`` = count of bin k + 1 in
        parent configuration j + 1); None for the variables that have no table in
        this network (the ``(t)`` and static inputs of the transition network).
    order : ndarray of int64
        Stable topological order (smallest ready index first) of the variables that
        have a table.
    """

    labels: tuple[str, ...]
    graph: np.ndarray
    cardinalities: np.ndarray
    parents: tuple[np.ndarray, ...]
    counts: tuple[np.ndarray | None, ...]
    order: np.ndarray

    def strides(self, variable: int) -> np.ndarray:
        """Column-index strides of ``variable``'s parents: ``prod_{l<k} r_{p_l}`` (int64)."""
        r = self.cardinalities[self.parents[variable]]
        if not r.size:
            return np.zeros(0, np.int64)
        return np.concatenate([[1], np.cumprod(r[:-1])]).astype(np.int64)

    def column(self, variable: int, bins) -> np.ndarray:
        """0-based column of ``variable``'s table for the parent bins in ``bins``.

        Parameters
        ----------
        variable : int
            Index of the child variable.
        bins : array_like of int, (..., m)
            1-based bins of every variable of this network (only the parents are read).

        Returns
        -------
        ndarray of int64, (...)
            ``sum_k (x_{p_k} - 1) prod_{l<k} r_{p_l}`` (the first parent varies fastest).
        """
        bins = np.asarray(bins, dtype=np.int64)
        parents = self.parents[variable]
        return ((bins[..., parents] - 1) * self.strides(variable)).sum(axis=-1)

    def probabilities(self, variable: int, prior: float | str = 0.0) -> np.ndarray:
        """Normalized table ``(N + alpha) / sum`` of ``variable``, (r_i, q_i).

        An all-zero column (with ``alpha = 0``) gets probability 1 on bin 1, which is
        what the sampler (and the reference) draws from it.
        """
        weights = _weights(self.counts[variable], prior)
        totals = weights.sum(axis=0)
        out = np.zeros_like(weights)
        nonzero = totals > 0
        out[:, nonzero] = weights[:, nonzero] / totals[nonzero]
        out[0, ~nonzero] = 1.0
        return out


@dataclass(frozen=True, eq=False)
class EncounterModel:
    """A parsed uncorrelated encounter model (immutable; every array is read-only).

    Attributes
    ----------
    name : str
        Model name (``"paraglider"``, ... or the file stem for a user file).
    source : str
        Path of the parsed file.
    variables : tuple of str, (n,)
        Short names of the initial variables (``"L", "v", "vdot", "hdot", "psidot"``;
        ``"G", "A"`` in vfr; an unknown label is kept as it is).
    initial : BayesianNetwork
        The initial network (n variables, every one with a table).
    transition : BayesianNetwork
        The transition network: the n initial variables (dynamic ones as ``(t)``), then
        the d ``(t+1)`` copies, which alone have tables.
    boundaries : tuple of (ndarray of float64, (r_i + 1,)) or None
        Ascending bin edges of each initial variable, None for a categorical (``*``).
    resample_rates : ndarray of float64, (n,)
        Probability per 1-s step of redrawing a value whose bin did not change.
    zero_bins : ndarray of int64, (n,)
        1-based zero bin of each variable (its value is exactly 0), 0 if none: the last
        bin with ``b_k < 0 < b_{k+1}`` of a variable with more than 2 edges.
    dynamic : ndarray of int64, (d,)
        Indices of the dynamic variables (those with a ``(t)``/``(t+1)`` pair).
    successors : ndarray of int64, (d,)
        Transition-network index of the ``(t+1)`` copy of each dynamic variable.
    """

    name: str
    source: str
    variables: tuple[str, ...]
    initial: BayesianNetwork
    transition: BayesianNetwork
    boundaries: tuple[np.ndarray | None, ...]
    resample_rates: np.ndarray
    zero_bins: np.ndarray
    dynamic: np.ndarray
    successors: np.ndarray

    @property
    def labels(self) -> tuple[str, ...]:
        """Labels of the initial variables as in the file."""
        return self.initial.labels

    @property
    def cardinalities(self) -> np.ndarray:
        """Number of bins of each initial variable, (n,) int64."""
        return self.initial.cardinalities

    @property
    def n_variables(self) -> int:
        return len(self.variables)

    def has(self, name: str) -> bool:
        """True if the model has the variable ``name`` (short name or label)."""
        return name in self.variables or name in self.labels

    def index(self, name: str) -> int:
        """Index of an initial variable from its short name or its label."""
        if name in self.variables:
            return self.variables.index(name)
        if name in self.labels:
            return self.labels.index(name)
        raise ConfigError("variable", f"{name!r} is not a variable of model {self.name!r}; "
                          f"expected one of {', '.join(self.variables)}")

    def marginal_counts(self, name: str) -> np.ndarray:
        """Row sums of the variable's initial count table (its marginal counts), (r,)."""
        return self.initial.counts[self.index(name)].sum(axis=1)


# --------------------------------------------------------------------------------------
# Parsing
# --------------------------------------------------------------------------------------
def load_model(name_or_path: str | os.PathLike) -> EncounterModel:
    """Read an encounter model by name or from a file.

    Parameters
    ----------
    name_or_path : str or path-like
        One of :data:`MODEL_NAMES` (``paraglider, paramotor, glider, balloon,
        skydiving, vfr``; read from the package data, cached) or the path of a file
        in the format of FORMAT.md.

    Returns
    -------
    EncounterModel

    Raises
    ------
    ConfigError
        Unknown name or missing file (field ``model``); a malformed file, with one
        line naming the file and section and the expected against the found count,
        e.g. ``paraglider_v1.txt: N_initial: expected 9156 values, found 9155``.
    """
    if isinstance(name_or_path, str) and name_or_path in MODEL_FILES:
        return _load_builtin(name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        hint = close_key_hint(str(name_or_path), MODEL_NAMES, list_known=False)
        raise ConfigError("model", f"unknown model {str(name_or_path)!r}{hint}: expected one of "
                          f"{', '.join(MODEL_NAMES)} or the path of a model file")
    return parse_model(path.read_bytes(), name=path.stem, source=str(path))


@functools.cache
def _load_builtin(name: str) -> EncounterModel:
    resource = resources.files("evade") / "data" / "encounter_models" / MODEL_FILES[name]
    return parse_model(resource.read_bytes(), name=name, source=str(resource))


def _fail(source: str, section: str, reason: str):
    raise ConfigError(f"{Path(source).name}: {section}", reason)


def _split_sections(text: str, source: str) -> dict[str, list[str]]:
    sections: dict[str, list[str]] = {}
    current = None
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            current = line[1:].strip()
            if current in sections:
                _fail(source, current, f"section appears twice (line {number})")
            sections[current] = []
        elif current is None:
            _fail(source, "header", f"line {number} comes before the first '#' section")
        else:
            sections[current].append(line)
    for name in _SECTIONS:
        if name not in sections:
            _fail(source, name, "section missing")
    return sections


def _one_line(lines: list[str], source: str, section: str) -> str:
    if len(lines) != 1:
        _fail(source, section, f"expected 1 line, found {len(lines)}")
    return lines[0]


def _integers(tokens: list[str], source: str, section: str, *, minimum: int) -> np.ndarray:
    values = np.empty(len(tokens), dtype=np.int64)
    for position, token in enumerate(tokens):
        try:
            number = int(token)
        except ValueError:
            try:
                real = float(token)
            except ValueError:
                real = math.nan
            if not (math.isfinite(real) and real.is_integer()):
                _fail(source, section, f"value {position + 1} ({token!r}) is not an integer")
            number = int(real)
        if number < minimum:
            _fail(source, section, f"value {position + 1} ({token!r}) is below {minimum}")
        values[position] = number
    return values


def _parse_labels(lines: list[str], source: str, section: str) -> tuple[str, ...]:
    names = tuple(part.strip().strip('"').strip() for part in _one_line(lines, source, section)
                  .split(","))
    if not names or any(not name for name in names):
        _fail(source, section, "an empty variable name")
    if len(set(names)) != len(names):
        _fail(source, section, "a variable name appears twice")
    return names


def _parse_graph(lines: list[str], n: int, source: str, section: str) -> np.ndarray:
    rows = [line.split() for line in lines]
    found = sum(len(row) for row in rows)
    if len(rows) != n or found != n * n:
        _fail(source, section, f"expected {n * n} values ({n} rows of {n}), found {found} "
                               f"({len(rows)} rows)")
    for number, row in enumerate(rows, start=1):
        if len(row) != n:
            _fail(source, section, f"expected {n} values in row {number}, found {len(row)}")
    values = _integers([token for row in rows for token in row], source, section, minimum=0)
    if np.any(values > 1):
        _fail(source, section, "values must be 0 or 1")
    return values.reshape(n, n).astype(bool)


def _stable_topological_order(graph: np.ndarray, nodes) -> list[int] | None:
    """Smallest-ready-index-first order of ``nodes`` (edges from outside count as done)."""
    nodes = sorted(int(i) for i in nodes)
    inside = set(nodes)
    placed: set[int] = set()
    order: list[int] = []
    while len(order) < len(nodes):
        for i in nodes:
            if i in placed:
                continue
            parents = np.flatnonzero(graph[:, i])
            if all(p in placed or p not in inside for p in parents):
                order.append(i)
                placed.add(i)
                break
        else:
            return None
    return order


def _build_network(labels, graph, r, flat, first_table, source, suffix) -> BayesianNetwork:
    m = len(labels)
    order = _stable_topological_order(graph, range(first_table, m))
    if order is None:  # checked before the tables: a cycle also changes their sizes
        _fail(source, f"G_{suffix}", "the graph has a cycle")
    parents = tuple(np.flatnonzero(graph[:, i]).astype(np.int64) for i in range(m))
    sizes = [int(r[i] * np.prod(r[parents[i]], dtype=np.int64)) if i >= first_table else 0
             for i in range(m)]
    expected = sum(sizes)
    if flat.size != expected:
        _fail(source, f"N_{suffix}", f"expected {expected} values, found {flat.size}")
    counts: list[np.ndarray | None] = []
    offset = 0
    for i in range(m):
        if i < first_table:
            counts.append(None)
            continue
        q = sizes[i] // int(r[i])
        table = flat[offset: offset + sizes[i]].reshape(q, int(r[i])).T.copy()  # column-major
        table.setflags(write=False)
        counts.append(table)
        offset += sizes[i]
    for array in (graph, r, *parents):
        array.setflags(write=False)
    order_array = np.asarray(order, dtype=np.int64)
    order_array.setflags(write=False)
    return BayesianNetwork(tuple(labels), graph, r, parents, tuple(counts), order_array)


def parse_model(data: bytes | str, *, name: str = "model", source: str = "<model>"
                ) -> EncounterModel:
    """Parse the text of a model file (FORMAT.md section 1).

    Parameters
    ----------
    data : bytes or str
        File content.
    name : str
        Name given to the model.
    source : str
        Path or description used in error messages.

    Returns
    -------
    EncounterModel

    Raises
    ------
    ConfigError
        One line ``<file>: <section>: <reason>`` for a malformed file.
    """
    if isinstance(data, bytes):
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError as error:
            _fail(source, "file", f"not a text file ({error.reason} at byte {error.start})")
    sections = _split_sections(data, source)

    labels0 = _parse_labels(sections["labels_initial"], source, "labels_initial")
    n = len(labels0)
    graph0 = _parse_graph(sections["G_initial"], n, source, "G_initial")
    r0 = _integers(_one_line(sections["r_initial"], source, "r_initial").split(), source,
                   "r_initial", minimum=1)
    if r0.size != n:
        _fail(source, "r_initial", f"expected {n} values, found {r0.size}")
    flat0 = _integers(_one_line(sections["N_initial"], source, "N_initial").split(), source,
                      "N_initial", minimum=0)
    initial = _build_network(labels0, graph0, r0, flat0, 0, source, "initial")

    labels1 = _parse_labels(sections["labels_transition"], source, "labels_transition")
    dynamic: list[int] = []
    if len(labels1) < n:
        _fail(source, "labels_transition", f"expected at least {n} names (the initial "
                                           f"variables first), found {len(labels1)}")
    for i in range(n):
        if labels1[i] == labels0[i]:
            continue
        if labels1[i] == labels0[i] + "(t)":
            dynamic.append(i)
            continue
        _fail(source, "labels_transition", f"name {i + 1} is {labels1[i]!r}, expected "
                                           f"{labels0[i]!r} or {labels0[i] + '(t)'!r}")
    d = len(dynamic)
    if len(labels1) != n + d:
        _fail(source, "labels_transition", f"expected {n + d} names ({n} initial variables "
                                           f"and {d} (t+1) copies), found {len(labels1)}")
    successors = []
    for i in dynamic:
        name_next = labels0[i] + "(t+1)"
        if name_next not in labels1[n:]:
            _fail(source, "labels_transition", f"no {name_next!r} for {labels1[i]!r}")
        successors.append(n + labels1[n:].index(name_next))
    m = n + d
    graph1 = _parse_graph(sections["G_transition"], m, source, "G_transition")
    for i in range(n):
        if graph1[:, i].any():
            _fail(source, "G_transition", f"{labels1[i]!r} has parents; only the (t+1) "
                                          "variables may have parents")
    r1 = _integers(_one_line(sections["r_transition"], source, "r_transition").split(),
                   source, "r_transition", minimum=1)
    if r1.size != m:
        _fail(source, "r_transition", f"expected {m} values, found {r1.size}")
    if not np.array_equal(r1[:n], r0):
        _fail(source, "r_transition", f"the first {n} values {r1[:n].tolist()} differ from "
                                      f"r_initial {r0.tolist()}")
    for i, j in zip(dynamic, successors, strict=True):
        if r1[j] != r0[i]:
            _fail(source, "r_transition", f"{labels1[j]!r} has {r1[j]} bins, expected "
                                          f"{r0[i]} as {labels1[i]!r}")
    flat1 = _integers(_one_line(sections["N_transition"], source, "N_transition").split(),
                      source, "N_transition", minimum=0)
    transition = _build_network(labels1, graph1, r1, flat1, n, source, "transition")

    boundary_lines = sections["boundaries"]
    if len(boundary_lines) != n:
        _fail(source, "boundaries", f"expected {n} lines, found {len(boundary_lines)}")
    boundaries: list[np.ndarray | None] = []
    for i, line in enumerate(boundary_lines):
        if line.strip() == "*":
            boundaries.append(None)
            continue
        tokens = line.split()
        if len(tokens) != r0[i] + 1:
            _fail(source, "boundaries", f"expected {r0[i] + 1} values for {labels0[i]!r} "
                                        f"(r = {r0[i]} bins), found {len(tokens)}")
        try:
            edges = np.array([float(t) for t in tokens])
        except ValueError:
            _fail(source, "boundaries", f"a value of {labels0[i]!r} is not a number")
        if not np.all(np.isfinite(edges)) or np.any(np.diff(edges) <= 0):
            _fail(source, "boundaries", f"the edges of {labels0[i]!r} must be finite and "
                                        "strictly ascending")
        edges.setflags(write=False)
        boundaries.append(edges)

    tokens = _one_line(sections["resample_rates"], source, "resample_rates").split()
    if len(tokens) != n:
        _fail(source, "resample_rates", f"expected {n} values, found {len(tokens)}")
    try:
        rates = np.array([float(t) for t in tokens])
    except ValueError:
        _fail(source, "resample_rates", "a value is not a number")
    if not np.all((rates >= 0) & (rates <= 1)):
        _fail(source, "resample_rates", "values must lie in [0, 1]")

    zero_bins = np.zeros(n, dtype=np.int64)
    for i, edges in enumerate(boundaries):
        if edges is None or edges.size <= 2:
            continue
        inside = np.flatnonzero((edges[:-1] < 0) & (edges[1:] > 0))
        if inside.size:
            zero_bins[i] = inside[-1] + 1
    dynamic_array = np.asarray(dynamic, dtype=np.int64)
    successor_array = np.asarray(successors, dtype=np.int64)
    for array in (rates, zero_bins, dynamic_array, successor_array):
        array.setflags(write=False)
    return EncounterModel(
        name=name, source=source,
        variables=tuple(_SHORT_NAMES.get(label, label) for label in labels0),
        initial=initial, transition=transition, boundaries=tuple(boundaries),
        resample_rates=rates, zero_bins=zero_bins, dynamic=dynamic_array,
        successors=successor_array)


def _as_model(model: EncounterModel | str | os.PathLike) -> EncounterModel:
    return model if isinstance(model, EncounterModel) else load_model(model)


# --------------------------------------------------------------------------------------
# Sampling the networks
# --------------------------------------------------------------------------------------
def _weights(counts: np.ndarray, prior: float | str) -> np.ndarray:
    weights = counts.astype(np.float64)
    if isinstance(prior, str):
        return weights + 1.0 / counts.size  # 'dbe': 1 / (r_i q_i)
    return weights + prior if prior else weights


def _check_prior(prior) -> float | str:
    if isinstance(prior, str):
        if prior != "dbe":
            raise ConfigError("prior", f"must be a number >= 0 or 'dbe', got {prior!r}")
        return prior
    if isinstance(prior, bool) or not isinstance(prior, int | float | np.floating | np.integer):
        raise ConfigError("prior", f"must be a number >= 0 or 'dbe', got {prior!r}")
    value = float(prior)
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError("prior", f"must be a finite number >= 0 or 'dbe', got {prior!r}")
    return value


class _PackedNetwork(NamedTuple):
    cumulative: np.ndarray  # float64: per table, column after column, cumulative weights
    offsets: np.ndarray     # int64 (m,): start of each table, -1 if none
    cardinalities: np.ndarray
    parent_pointer: np.ndarray  # int64 (m + 1,): CSR pointer into parent_index
    parent_index: np.ndarray
    parent_stride: np.ndarray
    order: np.ndarray


def _pack(network: BayesianNetwork, prior: float | str) -> _PackedNetwork:
    pieces, offsets, position = [], np.full(len(network.labels), -1, np.int64), 0
    for i, counts in enumerate(network.counts):
        if counts is None:
            continue
        cumulative = np.cumsum(_weights(counts, prior), axis=0)
        pieces.append(cumulative.T.ravel())  # column j at [j r, (j + 1) r)
        offsets[i] = position
        position += cumulative.size
    pointer = np.concatenate([[0], np.cumsum([p.size for p in network.parents])])
    index = np.concatenate([*network.parents, np.zeros(0, np.int64)]).astype(np.int64)
    stride = np.concatenate([network.strides(i) for i in range(len(network.labels))]
                            + [np.zeros(0, np.int64)]).astype(np.int64)
    return _PackedNetwork(np.concatenate(pieces), offsets,
                          network.cardinalities.astype(np.int64), pointer.astype(np.int64),
                          index, stride, network.order.astype(np.int64))


@functools.lru_cache(maxsize=64)
def _packed_model(model: EncounterModel, prior: float | str):
    return _pack(model.initial, prior), _pack(model.transition, prior)


@inline_kernel
def _column(state, pointer, index, stride, variable):
    column = 0
    for e in range(pointer[variable], pointer[variable + 1]):
        column += state[index[e]] * stride[e]
    return column


@inline_kernel
def _draw(cumulative, offset, cardinality, column, uniform):
    """0-based bin: the first k with cumsum(w)_k >= u sum(w); bin 0 for an all-zero column."""
    base = offset + column * cardinality
    target = uniform * cumulative[base + cardinality - 1]
    for k in range(cardinality):
        if cumulative[base + k] >= target:
            return k
    return cardinality - 1


@kernel
def _sample_bins_kernel(i_cum, i_off, i_card, i_ptr, i_idx, i_stride, i_order,
                        t_cum, t_off, t_card, t_ptr, t_idx, t_stride, t_order,
                        dynamic, successors, preset, u_initial, u_transition, bins, zero_draws):
    n_tracks, n_steps, n = bins.shape
    state = np.zeros(t_card.shape[0], np.int64)
    for track in range(n_tracks):
        hits = 0
        for a in range(i_order.shape[0]):
            i = i_order[a]
            if preset[track, i] >= 0:
                state[i] = preset[track, i]
                continue
            column = _column(state, i_ptr, i_idx, i_stride, i)
            if i_cum[i_off[i] + column * i_card[i] + i_card[i] - 1] == 0.0:
                hits += 1
            state[i] = _draw(i_cum, i_off[i], i_card[i], column, u_initial[track, i])
        for i in range(n):
            bins[track, 0, i] = state[i] + 1
        for t in range(1, n_steps):
            for a in range(t_order.shape[0]):
                c = t_order[a]
                column = _column(state, t_ptr, t_idx, t_stride, c)
                if t_cum[t_off[c] + column * t_card[c] + t_card[c] - 1] == 0.0:
                    hits += 1
                state[c] = _draw(t_cum, t_off[c], t_card[c], column, u_transition[track, t - 1, a])
            for e in range(dynamic.shape[0]):
                state[dynamic[e]] = state[successors[e]]  # (t+1) becomes (t)
            for i in range(n):
                bins[track, t, i] = state[i] + 1
        zero_draws[track] = hits


@dataclass(frozen=True, eq=False)
class SampledBins:
    """Output of :func:`sample_bins`.

    Attributes
    ----------
    bins : ndarray of int64, (n_tracks, n_steps, n)
        1-based bin of every initial variable at t = 0 .. n_steps - 1 s.
    zero_column_draws : ndarray of int64, (n_tracks,)
        Number of draws of each track from an all-zero column (which return bin 1,
        as the reference does; possible only with ``prior = 0``).
    """

    bins: np.ndarray
    zero_column_draws: np.ndarray


def _check_count(field: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(field, f"must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ConfigError("rng", f"must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _preset_array(model: EncounterModel, preset, n_tracks: int) -> np.ndarray:
    """0-based preset bins (n_tracks, n), -1 where free; validated."""
    n = model.n_variables
    out = np.full((n_tracks, n), -1, dtype=np.int64)
    if preset is None:
        return out
    if isinstance(preset, Mapping):
        for name, value in preset.items():
            i = model.index(name)
            values = np.asarray(value)
            if not np.issubdtype(values.dtype, np.integer) or values.ndim > 1 or (
                    values.ndim == 1 and values.shape[0] != n_tracks):
                raise ConfigError(f"preset.{name}", f"must be an integer bin or {n_tracks} "
                                                    "integer bins")
            out[:, i] = values - 1
    else:
        values = np.asarray(preset)
        if not np.issubdtype(values.dtype, np.integer) or values.shape not in ((n,),
                                                                            (n_tracks, n)):
            raise ConfigError("preset", f"must be a mapping or an integer array of shape ({n},) "
                                        f"or ({n_tracks}, {n}) (0 = free), got {values.shape}")
        out[:] = values - 1
    r = model.cardinalities
    fixed = out >= 0
    if np.any(out < -1) or np.any(out >= r):
        bad = int(np.flatnonzero(((out < -1) | (out >= r)).any(axis=0))[0])
        raise ConfigError(f"preset.{model.variables[bad]}", f"bins run from 1 to {r[bad]}")
    for i in range(n):
        parents = model.initial.parents[i]
        if parents.size and np.any(fixed[:, i] & ~fixed[:, parents].all(axis=1)):
            names = ", ".join(model.variables[p] for p in parents)
            raise ConfigError(f"preset.{model.variables[i]}",
                              f"a preset variable needs its parents ({names}) preset too "
                              "(see condition_preset)")
    return out


def sample_bins(model: EncounterModel | str, n_tracks: int, n_steps: int,
                rng: np.random.Generator, *, preset=None, prior: float | str = 0.0
                ) -> SampledBins:
    """Sample bins of the initial network, then of the dynamic network step by step.

    The initial network is drawn in its stable topological order, then for each step
    t = 1 .. n_steps - 1 every ``(t+1)`` variable is drawn in the transition network's
    order from the column of its parents' current bins (recomputed at every step),
    and the ``(t+1)`` bins become the ``(t)`` bins (FORMAT.md section 3). Each draw
    takes u ~ U[0, 1) and returns the first bin k with ``cumsum(w)_k >= u sum(w)``,
    ``w = N[:, j] + alpha``; an all-zero column returns bin 1 and is counted.

    Parameters
    ----------
    model : EncounterModel or str
        The model or its name.
    n_tracks : int
        Number of independent tracks (>= 0).
    n_steps : int
        Number of 1-s samples per track, t = 0 .. n_steps - 1 (>= 1).
    rng : numpy.random.Generator
        Source of every random number (``n_tracks * (n + (n_steps - 1) d)`` uniforms).
    preset : mapping or array of int, optional
        Initial bins to fix (1-based): ``{"L": 1}`` or ``{"L": array (n_tracks,)}`` by
        short name or label, or an array (n,) or (n_tracks, n) with 0 = free. A preset
        variable needs its parents preset (use :func:`condition_preset` to draw them
        from their posterior).
    prior : float or "dbe"
        Dirichlet pseudo-count alpha added to every cell (0, the reference's default),
        or ``"dbe"``: ``1 / (r_i q_i)`` for each table.

    Returns
    -------
    SampledBins
        ``bins`` (n_tracks, n_steps, n) int64 1-based and ``zero_column_draws``.
    """
    model = _as_model(model)
    n_tracks = _check_count("n_tracks", n_tracks, 0)
    n_steps = _check_count("n_steps", n_steps, 1)
    rng = _check_rng(rng)
    prior = _check_prior(prior)
    presets = _preset_array(model, preset, n_tracks)
    init, trans = _packed_model(model, prior)
    n, d = model.n_variables, trans.order.size
    u_initial = rng.random((n_tracks, n))
    u_transition = rng.random((n_tracks, n_steps - 1, d))
    bins = np.empty((n_tracks, n_steps, n), dtype=np.int64)
    zero_draws = np.zeros(n_tracks, dtype=np.int64)
    _sample_bins_kernel(*init, *trans, model.dynamic, model.successors, presets, u_initial,
                        u_transition, bins, zero_draws)
    total = int(zero_draws.sum())
    if total:
        logger.info("%s: %d draw(s) from all-zero columns in %d of %d tracks (bin 1 returned)",
                    model.name, total, int(np.count_nonzero(zero_draws)), n_tracks)
    return SampledBins(bins, zero_draws)


def condition_preset(model: EncounterModel | str, fixed: Mapping[str, int], n_tracks: int,
                     rng: np.random.Generator, *, prior: float | str = 0.0) -> np.ndarray:
    """Preset bins for ``fixed`` values, their ancestors drawn from the exact posterior.

    Presetting a variable whose parents are free would leave the parents at their
    prior; this draws the ancestors A of the fixed variables F from
    ``P(x_A | x_F) ∝ prod_{i in A ∪ F} P(x_i | x_pa(i))`` by enumeration, so that
    :func:`sample_bins` with the result samples the conditional distribution
    given ``x_F``. For a root (L in every model but vfr) it is just the fixed bin.

    Parameters
    ----------
    model : EncounterModel or str
    fixed : mapping of str to int
        Variable (short name or label) -> 1-based bin.
    n_tracks : int
    rng : numpy.random.Generator
        Used only if an ancestor has to be drawn.
    prior : float or "dbe"
        As in :func:`sample_bins`.

    Returns
    -------
    ndarray of int64, (n_tracks, n)
        1-based preset bins, 0 = free; pass as ``preset`` to :func:`sample_bins`.
    """
    model = _as_model(model)
    n_tracks = _check_count("n_tracks", n_tracks, 0)
    prior = _check_prior(prior)
    net, n = model.initial, model.n_variables
    preset = np.zeros((n_tracks, n), dtype=np.int64)
    fixed_index = {}
    for name, value in fixed.items():
        i = model.index(name)
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or not (
                1 <= value <= net.cardinalities[i]):
            raise ConfigError(f"preset.{name}", f"must be a bin 1..{net.cardinalities[i]}")
        fixed_index[i] = int(value)
        preset[:, i] = value
    ancestors: set[int] = set()
    stack = list(fixed_index)
    while stack:
        for p in net.parents[stack.pop()]:
            if int(p) not in ancestors:
                ancestors.add(int(p))
                stack.append(int(p))
    ancestors -= set(fixed_index)
    if not ancestors:
        return preset
    free = sorted(ancestors)
    sizes = [int(net.cardinalities[i]) for i in free]
    if math.prod(sizes) > MAX_POSTERIOR_STATES:
        raise ConfigError("preset", f"{math.prod(sizes)} ancestor states to enumerate "
                                    f"(limit {MAX_POSTERIOR_STATES})")
    states = np.array(list(itertools.product(*[range(1, s + 1) for s in sizes])), np.int64)
    full = np.ones((states.shape[0], n), dtype=np.int64)
    full[:, free] = states
    for i, value in fixed_index.items():
        full[:, i] = value
    weight = np.ones(states.shape[0])
    for i in free + list(fixed_index):
        table = net.probabilities(i, prior)
        weight *= table[full[:, i] - 1, net.column(i, full)]
    if not weight.sum() > 0:
        raise ConfigError("preset", f"{fixed} has probability 0 in model {model.name!r}")
    cumulative = np.cumsum(weight / weight.sum())
    picks = np.minimum(np.searchsorted(cumulative, rng.random(n_tracks) * cumulative[-1],
                                       side="left"), states.shape[0] - 1)
    preset[:, free] = states[picks]
    return preset


# --------------------------------------------------------------------------------------
# Continuous values
# --------------------------------------------------------------------------------------
def _check_bins(model: EncounterModel, bins) -> np.ndarray:
    bins = np.asarray(bins)
    if bins.ndim != 3 or bins.shape[2] != model.n_variables or not np.issubdtype(
            bins.dtype, np.integer):
        raise ConfigError("bins", f"must be an integer array (n_tracks, n_steps, "
                                  f"{model.n_variables}), got {bins.dtype} {bins.shape}")
    if bins.size and (np.any(bins < 1) or np.any(bins > model.cardinalities)):
        raise ConfigError("bins", "bins run from 1 to the cardinality of each variable")
    return bins.astype(np.int64, copy=False)


def dediscretize(model: EncounterModel | str, bins, rng: np.random.Generator) -> np.ndarray:
    """Continuous values of sampled bins, with the resample rates (FORMAT.md section 3).

    ``val[0] = U(bin[0])``; for t >= 1 a new value ``U(bin[t])`` is drawn if the bin
    changed or, with probability ``resample_rates[i]``, if it did not; otherwise the
    previous value is kept. ``U`` is the bin index for a categorical variable, exactly
    0 in the zero bin, otherwise ``a + (b - a) u`` on the bin ``[a, b)``.

    Parameters
    ----------
    model : EncounterModel or str
    bins : array of int, (n_tracks, n_steps, n)
        1-based bins (``SampledBins.bins``).
    rng : numpy.random.Generator
        Draws ``2 bins.size`` uniforms.

    Returns
    -------
    ndarray of float64, (n_tracks, n_steps, n)
        Values in the native units of :data:`UNITS` (ft, kt, kt/s, ft/min, deg/s, index).
    """
    model = _as_model(model)
    bins = _check_bins(model, bins)
    rng = _check_rng(rng)
    u_value = rng.random(bins.shape)
    u_resample = rng.random(bins.shape)
    n_tracks, n_steps, n = bins.shape
    values = np.empty(bins.shape)
    steps = np.arange(n_steps)
    for i in range(n):
        b = bins[:, :, i]
        edges = model.boundaries[i]
        if edges is None:
            fresh = b.astype(np.float64)
        else:
            low, high = edges[b - 1], edges[b]
            fresh = low + (high - low) * u_value[:, :, i]
            if model.zero_bins[i]:
                fresh[b == model.zero_bins[i]] = 0.0
        event = np.ones(b.shape, dtype=bool)
        event[:, 1:] = (b[:, 1:] != b[:, :-1]) | (u_resample[:, 1:, i] < model.resample_rates[i])
        last_event = np.maximum.accumulate(np.where(event, steps, 0), axis=1)
        values[:, :, i] = np.take_along_axis(fresh, last_event, axis=1)
    return values


# --------------------------------------------------------------------------------------
# Tracks
# --------------------------------------------------------------------------------------
class DynamicLimits(NamedTuple):
    """Limits of ``getDynamicLimits`` (reference units).

    Attributes
    ----------
    speed_min_ft_s, speed_max_ft_s : float or None
        Speed range [ft/s]; None for a model without v (balloon).
    vertical_rate_max_ft_s : float or None
        Largest allowed ``|hdot|`` [ft/s]; None for a model without hdot.
    """

    speed_min_ft_s: float | None
    speed_max_ft_s: float | None
    vertical_rate_max_ft_s: float | None


def _quantile_upper_edges(model: EncounterModel, name: str) -> tuple[float, float]:
    counts = model.marginal_counts(name).astype(np.float64)
    cumulative = np.cumsum(counts) / counts.sum()
    edges = model.boundaries[model.index(name)]
    low, high = (int(np.argmax(cumulative >= q - 1e-12)) for q in LIMIT_QUANTILES)
    return float(edges[low + 1]), float(edges[high + 1])


def dynamic_limits(model: EncounterModel | str, *, rotorcraft: bool = False) -> DynamicLimits:
    """Speed and vertical-rate limits of a model (the reference's ``getDynamicLimits``).

    Parameters
    ----------
    model : EncounterModel or str
    rotorcraft : bool
        If False (every model here), the lower speed limit is floored at 30 ft/s.

    Returns
    -------
    DynamicLimits
        e.g. paraglider: speed [30, 59.07] ft/s, ``|hdot|`` <= 12.5 ft/s.
    """
    model = _as_model(model)
    speed_min = speed_max = vertical = None
    if model.has("v"):
        low, high = _quantile_upper_edges(model, "v")
        speed_min, speed_max = low * KNOT_IN_FEET_PER_SECOND, high * KNOT_IN_FEET_PER_SECOND
        if not rotorcraft:
            speed_min = max(speed_min, MIN_SPEED_NON_ROTORCRAFT_FT_S)
    if model.has("hdot"):
        low, high = _quantile_upper_edges(model, "hdot")
        vertical = max(abs(low), abs(high)) / 60.0
    return DynamicLimits(speed_min, speed_max, vertical)


@dataclass(frozen=True, eq=False)
class Tracks:
    """Integrated tracks in evade's frame (ENU metres, seconds).

    Attributes
    ----------
    time : ndarray, (K,)
        0, 1, ..., K - 1 [s] (K = n_steps + 1).
    position : ndarray, (n_kept, K, 3)
        East, north, up [m]; up is the model's altitude AGL (from the L value).
    velocity : ndarray, (n_kept, K, 3)
        [m/s]; ``velocity[:, k]`` is the constant velocity from point k to k + 1.
    kept : ndarray of int64, (n_kept,)
        Index of each kept track among the integrated ones.
    dropped : dict of str to int
        Tracks dropped for ``"speed"``, ``"vertical_rate"``, ``"ground"`` (a track may
        count under several reasons) and ``"total"``.
    n_sampled : int
        Number of tracks integrated (kept + dropped).
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    kept: np.ndarray
    dropped: dict
    n_sampled: int


def sample_balloon_drift(rng: np.random.Generator, n_tracks: int,
                         speed_range_m_s: tuple[float, float] = (0.5, 5.0)) -> np.ndarray:
    """Chosen balloon drift: a constant wind, speed uniform in the range, direction uniform.

    Parameters
    ----------
    rng : numpy.random.Generator
    n_tracks : int
    speed_range_m_s : (float, float)
        Drift speed range [m/s].

    Returns
    -------
    ndarray, (n_tracks, 2)
        East and north drift velocity [m/s].
    """
    rng = _check_rng(rng)
    n_tracks = _check_count("n_tracks", n_tracks, 0)
    low, high = (float(x) for x in speed_range_m_s)
    if not (0 <= low <= high and math.isfinite(high)):
        raise ConfigError("balloon_drift_speed_m_s", f"needs 0 <= lo <= hi, got {speed_range_m_s}")
    speed = rng.uniform(low, high, n_tracks)
    direction = rng.uniform(-np.pi, np.pi, n_tracks)
    return np.stack([speed * np.cos(direction), speed * np.sin(direction)], axis=-1)


def _prepend_zero(steps: np.ndarray) -> np.ndarray:
    """Running sums with a leading 0: (n, T) -> (n, T + 1)."""
    out = np.zeros((steps.shape[0], steps.shape[1] + 1))
    np.cumsum(steps, axis=1, out=out[:, 1:])
    return out


def integrate_tracks(model: EncounterModel | str, values, *, drift_velocity_enu=None,
                     rotorcraft: bool = False, check_ground: bool = True) -> Tracks:
    """Euler tracks of sampled values, dynamic-limit check, conversion to ENU metres.

    The kinematics and limits are those of the module doc (the reference's
    ``sample2track`` and ``getDynamicLimits``).

    Parameters
    ----------
    model : EncounterModel or str
    values : array, (n_tracks, n_steps, n)
        Continuous values in native units (:func:`dediscretize`).
    drift_velocity_enu : array, (n_tracks, 2), optional
        Constant horizontal velocity [m/s] (east, north) of a model without v (balloon:
        required; :func:`sample_balloon_drift`). Not accepted for a model with v.
    rotorcraft : bool
        Passed to :func:`dynamic_limits`.
    check_ground : bool
        Drop tracks that go below 0 ft at their model altitude (the reference); False
        when the altitude is shifted afterwards (:func:`place_intruder`).

    Returns
    -------
    Tracks
    """
    model = _as_model(model)
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 3 or values.shape[2] != model.n_variables or values.shape[1] < 1:
        raise ConfigError("values", f"must have shape (n_tracks, n_steps >= 1, "
                                    f"{model.n_variables}), got {values.shape}")
    if not np.all(np.isfinite(values)):
        raise ConfigError("values", "must be finite")
    n_tracks, n_steps, _ = values.shape

    def column(name):
        return values[:, :, model.index(name)] if model.has(name) else np.zeros(
            (n_tracks, n_steps))

    altitude_ft = (values[:, 0, model.index("L")] if model.has("L") else np.zeros(n_tracks))
    vertical_ft_s = column("hdot") / 60.0
    z_ft = altitude_ft[:, None] + _prepend_zero(vertical_ft_s)
    vertical_at_points = np.concatenate([vertical_ft_s, vertical_ft_s[:, -1:]], axis=1)
    limits = dynamic_limits(model, rotorcraft=rotorcraft)
    bad_speed = np.zeros(n_tracks, dtype=bool)

    if model.has("v"):
        if drift_velocity_enu is not None:
            raise ConfigError("drift_velocity_enu", f"model {model.name!r} has a speed (v); "
                                                    "a drift applies only to a model without v")
        speed_ft_s = (values[:, 0, model.index("v")][:, None] * KNOT_IN_FEET_PER_SECOND
                      + _prepend_zero(column("vdot") * KNOT_IN_FEET_PER_SECOND))
        heading = np.radians(_prepend_zero(column("psidot")))  # clockwise from north
        north_ft_s, east_ft_s = speed_ft_s * np.cos(heading), speed_ft_s * np.sin(heading)
        north_ft = _prepend_zero(north_ft_s[:, :-1])
        east_ft = _prepend_zero(east_ft_s[:, :-1])
        position = np.stack([east_ft, north_ft, z_ft], axis=-1) * FEET
        velocity = np.stack([east_ft_s, north_ft_s, vertical_at_points], axis=-1) * FEET
        bad_speed = np.any((speed_ft_s < limits.speed_min_ft_s)
                           | (speed_ft_s > limits.speed_max_ft_s), axis=1)
    else:
        if drift_velocity_enu is None:
            raise ConfigError("drift_velocity_enu", f"model {model.name!r} has no speed (v): "
                                                    "give a horizontal drift (n_tracks, 2) m/s")
        drift = np.asarray(drift_velocity_enu, dtype=np.float64)
        if drift.shape != (n_tracks, 2) or not np.all(np.isfinite(drift)):
            raise ConfigError("drift_velocity_enu", f"must be finite with shape ({n_tracks}, 2)"
                                                    f", got {drift.shape}")
        seconds = np.arange(n_steps + 1, dtype=np.float64)
        position = np.empty((n_tracks, n_steps + 1, 3))
        position[:, :, :2] = drift[:, None, :] * seconds[None, :, None]
        position[:, :, 2] = z_ft * FEET
        velocity = np.empty_like(position)
        velocity[:, :, :2] = drift[:, None, :]
        velocity[:, :, 2] = vertical_at_points * FEET

    bad_vertical = (np.any(np.abs(vertical_ft_s) > limits.vertical_rate_max_ft_s, axis=1)
                    if limits.vertical_rate_max_ft_s is not None else np.zeros(n_tracks, bool))
    bad_ground = np.any(z_ft < 0, axis=1) if check_ground else np.zeros(n_tracks, bool)
    bad = bad_speed | bad_vertical | bad_ground
    kept = np.flatnonzero(~bad)
    dropped = {"speed": int(bad_speed.sum()), "vertical_rate": int(bad_vertical.sum()),
               "ground": int(bad_ground.sum()), "total": int(bad.sum())}
    return Tracks(np.arange(n_steps + 1, dtype=np.float64), position[kept], velocity[kept],
                  kept, dropped, n_tracks)


def sample_tracks(model: EncounterModel | str, n: int, duration_s: int,
                  rng: np.random.Generator, *, prior: float | str = 0.0,
                  balloon_drift_speed_m_s: tuple[float, float] = (0.5, 5.0),
                  max_candidates: int | None = None) -> Tracks:
    """``n`` kept tracks of ``duration_s`` seconds from a model (for figures).

    Samples, dediscretizes and integrates batches (dropping tracks that break the
    dynamic limits or go below ground at their model altitude) until ``n`` are kept.

    Parameters
    ----------
    model : EncounterModel or str
    n : int
        Tracks wanted.
    duration_s : int
        Track length [s]: ``duration_s`` samples, ``duration_s + 1`` points.
    rng : numpy.random.Generator
    prior : float or "dbe"
    balloon_drift_speed_m_s : (float, float)
        Drift speed range of a model without v [m/s].
    max_candidates : int, optional
        Give up (EvadeError) after this many sampled tracks (default 1000 n + 1000).

    Returns
    -------
    Tracks
        ``kept`` indexes the candidates in sampling order, ``dropped`` sums every batch.
    """
    model = _as_model(model)
    n = _check_count("n", n, 0)
    duration_s = _check_count("duration_s", duration_s, 1)
    limit = 1000 * n + 1000 if max_candidates is None else max_candidates
    positions, velocities, kept, sampled = [], [], [], 0
    dropped = {"speed": 0, "vertical_rate": 0, "ground": 0, "total": 0}
    while sum(len(k) for k in kept) < n:
        if sampled >= limit:
            raise EvadeError(f"{model.name}: only {sum(len(k) for k in kept)} of {n} tracks "
                             f"kept after {sampled} samples")
        batch = max(64, 2 * (n - sum(len(k) for k in kept)))
        values = dediscretize(model, sample_bins(model, batch, duration_s, rng,
                                                 prior=prior).bins, rng)
        drift = None if model.has("v") else sample_balloon_drift(rng, batch,
                                                                 balloon_drift_speed_m_s)
        tracks = integrate_tracks(model, values, drift_velocity_enu=drift)
        positions.append(tracks.position)
        velocities.append(tracks.velocity)
        kept.append(tracks.kept + sampled)
        for key in dropped:
            dropped[key] += tracks.dropped[key]
        sampled += batch
    position = np.concatenate(positions)[:n]
    velocity = np.concatenate(velocities)[:n]
    kept_index = np.concatenate(kept)[:n]
    return Tracks(np.arange(duration_s + 1, dtype=np.float64), position, velocity, kept_index,
                  dropped, sampled)


# --------------------------------------------------------------------------------------
# Encounters
# --------------------------------------------------------------------------------------
_Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
_NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class ModelEncounterDistribution(BaseModel):
    """How model tracks are placed against the host (module doc; SI units).

    Every field has a documented default (``ModelEncounterDistribution()``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    t_ca_s: tuple[_Positive, _Positive] = (15.0, 25.0)
    """time of closest approach after the start, uniform [lo, hi] [s]."""
    after_ca_s: _Positive = 15.0
    """track length after t_ca [s]."""
    hmd_max_m: _Positive = 30.48
    """horizontal miss distance ~ U(0, hmd_max) [m] (100 ft)."""
    vmd_max_m: _Positive = 9.144
    """vertical miss distance ~ U(-vmd_max, vmd_max) [m] (30 ft)."""
    course_weighting: Literal["relative-speed", "uniform"] = "relative-speed"
    """intruder course at t_ca: weighted by |v_i - v_o|, or uniform."""
    min_start_range_m: _NonNegative = 20.0
    """a candidate starting nearer than this to the host is rejected [m]."""
    condition_layer: bool = True
    """preset L to the layer of the host altitude + VMD."""
    balloon_drift_speed_m_s: tuple[_NonNegative, _NonNegative] = (0.5, 5.0)
    """drift speed of a model without v, uniform [lo, hi] [m/s] (chosen)."""
    prior: float | Literal["dbe"] = 0.0
    """Dirichlet prior of the sampler."""
    candidates_per_batch: Annotated[int, Field(ge=1, le=10_000)] = 16
    """tracks sampled at once while looking for an acceptable one."""
    max_batches: Annotated[int, Field(ge=1, le=10_000)] = 64
    """batches tried for one geometry before it is redrawn."""
    max_geometries: Annotated[int, Field(ge=1, le=10_000)] = 100
    """geometries tried before giving up (EvadeError)."""

    @model_validator(mode="after")
    def _consistent(self):
        for name in ("t_ca_s", "balloon_drift_speed_m_s"):
            lo, hi = getattr(self, name)
            if hi < lo:
                raise ValueError(f"{name}: needs lo <= hi")
        if not isinstance(self.prior, str) and not (math.isfinite(self.prior)
                                                    and self.prior >= 0):
            raise ValueError("prior: must be a finite number >= 0 or 'dbe'")
        return self


def make_model_distribution(**fields) -> ModelEncounterDistribution:
    """A :class:`ModelEncounterDistribution`, with ConfigError (field: reason) if invalid."""
    try:
        return ModelEncounterDistribution(**fields)
    except ValidationError as error:
        first = error.errors()[0]
        location = ".".join(str(p) for p in first["loc"]) or "distribution"
        message = first["msg"]
        if message.startswith("Value error, "):
            field, _, rest = message[len("Value error, "):].partition(": ")
            location, message = (field, rest) if rest else (location, field)
        raise ConfigError(location, message) from None


DEFAULT_MODEL_DISTRIBUTION = ModelEncounterDistribution()


class EncounterGeometry(NamedTuple):
    """Sampled miss geometry of one encounter.

    Attributes
    ----------
    t_ca_s : float
        Time of the unavoided closest approach [s].
    hmd_m : float
        Horizontal miss distance at t_ca [m].
    vmd_m : float
        Vertical miss distance at t_ca, intruder minus host [m].
    side : int
        +1: intruder on the left of the horizontal relative velocity, -1: right.
    """

    t_ca_s: float
    hmd_m: float
    vmd_m: float
    side: int


def _vector3(field: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ConfigError(field, f"must be 3 finite numbers (east, north, up), got {value!r}")
    return array


def sample_encounter_geometry(rng: np.random.Generator,
                              host_altitude_m: float | Callable[[float], float], *,
                              distribution: ModelEncounterDistribution =
                              DEFAULT_MODEL_DISTRIBUTION) -> EncounterGeometry:
    """Draw t_ca, HMD, side and VMD (module doc table).

    The intruder course is drawn afterwards by :func:`sample_course`, because its
    weighting by ``|v_i - v_o|`` needs the intruder's speed at t_ca, which depends on
    the track, whose altitude layer depends on VMD.

    Parameters
    ----------
    rng : numpy.random.Generator
    host_altitude_m : float or callable
        Host altitude AGL [m] (>= 0), or a function of time [s] giving it; VMD is
        redrawn while the host altitude at t_ca + VMD < 0.
    distribution : ModelEncounterDistribution

    Returns
    -------
    EncounterGeometry
    """
    rng = _check_rng(rng)
    t_ca = float(rng.uniform(*distribution.t_ca_s))
    altitude = float(host_altitude_m(t_ca) if callable(host_altitude_m) else host_altitude_m)
    if not (math.isfinite(altitude) and altitude >= 0):
        raise ConfigError("host_altitude_m", f"must be finite and >= 0 at t_ca, got {altitude}")
    hmd = float(rng.uniform(0.0, distribution.hmd_max_m))
    side = 1 if rng.random() < 0.5 else -1
    while True:  # terminates: half of the range is >= 0 for altitude >= 0
        vmd = float(rng.uniform(-distribution.vmd_max_m, distribution.vmd_max_m))
        if altitude + vmd >= 0:
            break
    return EncounterGeometry(t_ca, hmd, vmd, side)


def sample_course(rng: np.random.Generator, intruder_horizontal_speed_m_s: float,
                  host_velocity_enu, *, weighting: str = "relative-speed") -> float:
    """Intruder course at t_ca [rad, ENU, counter-clockwise from east] in [-pi, pi).

    ``"relative-speed"``: density proportional to ``|v_i(c) - v_o|`` (horizontal), by
    rejection from the uniform law with the bound ``|v_i| + |v_o|``; ``"uniform"``.

    Parameters
    ----------
    rng : numpy.random.Generator
    intruder_horizontal_speed_m_s : float
        ``|v_i|`` at t_ca [m/s].
    host_velocity_enu : array (3,) or (2,)
        Host velocity [m/s] (only east and north are used).
    weighting : {"relative-speed", "uniform"}

    Returns
    -------
    float
    """
    rng = _check_rng(rng)
    if weighting not in ("relative-speed", "uniform"):
        raise ConfigError("course_weighting", f"must be 'relative-speed' or 'uniform', "
                                              f"got {weighting!r}")
    host = np.asarray(host_velocity_enu, dtype=np.float64)[:2]
    speed = float(intruder_horizontal_speed_m_s)
    bound = speed + float(np.hypot(*host))
    while True:
        course = float(rng.uniform(-np.pi, np.pi))
        if weighting == "uniform" or bound == 0.0:
            return course
        relative = np.hypot(speed * math.cos(course) - host[0],
                            speed * math.sin(course) - host[1])
        if rng.random() * bound <= relative:
            return course


def _state_at(track_time, position, velocity, t):
    """Linear-interpolated position and the segment velocity at time t."""
    k = int(np.clip(np.searchsorted(track_time, t, side="right") - 1, 0, track_time.size - 2))
    fraction = (t - track_time[k]) / (track_time[k + 1] - track_time[k])
    point = position[k] + fraction * (position[k + 1] - position[k])
    return point, velocity[k] if t < track_time[-1] else velocity[-1]


def place_intruder(track_time, track_position_enu, track_velocity_enu, host_position_at_tca,
                   host_velocity_at_tca, t_ca: float, hmd: float, vmd: float, side: int,
                   course_rad: float):
    """Rotate and move one intruder track onto the sampled closest approach (FORMAT.md 5).

    The track is rotated about its own t_ca point so that its course at t_ca is
    ``course_rad``, moved horizontally so that ``P_i(t_ca) = P_o(t_ca) + side hmd n``
    with ``n = (-w_y, w_x) / |w|``, ``w = v_i(t_ca) - v_o(t_ca)`` (horizontal), and
    shifted vertically so that ``z_i(t_ca) = z_o(t_ca) + vmd``. Positions are
    interpolated linearly in time and the velocity at t_ca is that of the segment
    containing it (exact for :func:`integrate_tracks` output).

    Parameters
    ----------
    track_time : array, (K,)
        Strictly increasing times [s].
    track_position_enu, track_velocity_enu : array, (K, 3)
        Intruder track [m], [m/s].
    host_position_at_tca, host_velocity_at_tca : array, (3,)
        Host state at t_ca [m], [m/s].
    t_ca : float
        Time of closest approach [s], within the track.
    hmd : float
        Horizontal miss distance [m] (>= 0).
    vmd : float
        Vertical miss distance, intruder minus host [m].
    side : int
        +1 (intruder on the left of w) or -1.
    course_rad : float
        Intruder course at t_ca [rad, ENU, counter-clockwise from east].

    Returns
    -------
    time : ndarray, (K,) [s]
    position : ndarray, (K, 3) [m]
    velocity : ndarray, (K, 3) [m/s]
    """
    track_time = np.asarray(track_time, dtype=np.float64)
    position = np.asarray(track_position_enu, dtype=np.float64)
    velocity = np.asarray(track_velocity_enu, dtype=np.float64)
    if (track_time.ndim != 1 or track_time.size < 2 or position.shape != (track_time.size, 3)
            or velocity.shape != position.shape):
        raise ConfigError("track", f"needs time (K >= 2,) and position/velocity (K, 3), got "
                                   f"{track_time.shape}, {position.shape}, {velocity.shape}")
    if not (np.all(np.isfinite(position)) and np.all(np.isfinite(velocity))
            and np.all(np.diff(track_time) > 0)):
        raise ConfigError("track", "must be finite with strictly increasing times")
    host_position = _vector3("host_position_at_tca", host_position_at_tca)
    host_velocity = _vector3("host_velocity_at_tca", host_velocity_at_tca)
    t_ca, hmd, vmd, course = (float(x) for x in (t_ca, hmd, vmd, course_rad))
    if not track_time[0] <= t_ca <= track_time[-1]:
        raise ConfigError("t_ca", f"{t_ca} s lies outside the track [{track_time[0]}, "
                                  f"{track_time[-1]}] s")
    if not (math.isfinite(hmd) and hmd >= 0):
        raise ConfigError("hmd", f"must be finite and >= 0, got {hmd}")
    if not (math.isfinite(vmd) and math.isfinite(course)):
        raise ConfigError("vmd", "vmd and course_rad must be finite")
    if side not in (1, -1):
        raise ConfigError("side", f"must be +1 or -1, got {side!r}")
    point, velocity_ca = _state_at(track_time, position, velocity, t_ca)
    if math.hypot(velocity_ca[0], velocity_ca[1]) == 0.0:
        raise ConfigError("track", "the intruder has no horizontal velocity at t_ca: its "
                                   "course is undefined")
    turn = course - math.atan2(velocity_ca[1], velocity_ca[0])
    rotation = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    relative = rotation @ velocity_ca[:2] - host_velocity[:2]
    closing = math.hypot(relative[0], relative[1])
    if closing < 1e-9:
        raise ConfigError("host_velocity_at_tca", "the horizontal relative velocity at t_ca "
                                                  "is zero: the miss direction is undefined")
    normal = np.array([-relative[1], relative[0]]) / closing
    target = host_position[:2] + side * hmd * normal
    placed = np.empty_like(position)
    placed[:, :2] = (position[:, :2] - point[:2]) @ rotation.T + target
    placed[:, 2] = position[:, 2] + (host_position[2] + vmd - point[2])
    placed_velocity = np.empty_like(velocity)
    placed_velocity[:, :2] = velocity[:, :2] @ rotation.T
    placed_velocity[:, 2] = velocity[:, 2]
    return track_time.copy(), placed, placed_velocity


def layer_for_altitude(model: EncounterModel | str, altitude_m: float) -> int:
    """1-based L bin of an altitude AGL [m] (clamped; zero-probability layers skipped).

    The bin ``[b_k, b_{k+1})`` containing the altitude in feet, clamped to the first or
    last layer; a layer with zero marginal count is replaced by the nearest lower
    layer with positive count (or else the nearest higher one).
    """
    model = _as_model(model)
    edges = model.boundaries[model.index("L")]
    r = edges.size - 1
    layer = int(np.clip(np.searchsorted(edges, float(altitude_m) / FEET, side="right"), 1, r))
    counts = model.marginal_counts("L")
    if counts[layer - 1] > 0:
        return layer
    positive = np.flatnonzero(counts > 0) + 1
    lower = positive[positive < layer]
    return int(lower[-1]) if lower.size else int(positive[positive > layer][0])


class SampledIntruder(NamedTuple):
    """One placed intruder track (:func:`sample_intruder`).

    Attributes
    ----------
    time : ndarray, (K,)
        0 .. K - 1 [s] from the start of the encounter.
    position : ndarray, (K, 3)
        ENU [m].
    velocity : ndarray, (K, 3)
        [m/s], constant between consecutive points.
    variables : dict
        Scalars to record per campaign row: ``model``, ``t_ca_s``, ``hmd_m``, ``vmd_m``,
        ``side``, ``course_rad``, ``layer``, ``initial_bin_<var>``, ``initial_<var>_<unit>``
        (native units, e.g. ``initial_v_kt``), ``drift_speed_m_s`` (balloon),
        ``zero_column_draws``, ``candidates`` (tracks sampled), ``geometry_draws``,
        ``start_range_m`` and the unavoided closest approach to the straight-flying
        host: ``cpa_distance_m``, ``cpa_time_s``, ``cpa_horizontal_m``, ``cpa_vertical_m``.
    bins : ndarray of int64, (K - 1, n)
        The whole bin sequence of the track.
    """

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    variables: dict
    bins: np.ndarray


def closest_approach(time, intruder_position, host_position_0, host_velocity) -> dict:
    """Exact closest approach of a piecewise-linear track to a straight-flying host.

    Parameters
    ----------
    time : array, (K,) [s]
    intruder_position : array, (K, 3) [m]
    host_position_0 : array, (3,)
        Host position at t = 0 [m].
    host_velocity : array, (3,)
        Constant host velocity [m/s].

    Returns
    -------
    dict
        ``cpa_distance_m``, ``cpa_time_s``, ``cpa_horizontal_m``, ``cpa_vertical_m``
        (components at that instant, vertical = intruder minus host), ``start_range_m``.
    """
    time = np.asarray(time, dtype=np.float64)
    relative = (np.asarray(intruder_position, dtype=np.float64) - np.asarray(host_position_0)
                - time[:, None] * np.asarray(host_velocity)[None, :])
    start, step = relative[:-1], np.diff(relative, axis=0)
    length2 = np.einsum("ij,ij->i", step, step)
    fraction = np.where(length2 > 0, -np.einsum("ij,ij->i", start, step)
                        / np.where(length2 > 0, length2, 1.0), 0.0)
    fraction = np.clip(fraction, 0.0, 1.0)
    nearest = start + fraction[:, None] * step
    distance = np.linalg.norm(nearest, axis=1)
    k = int(np.argmin(distance))
    return {"cpa_distance_m": float(distance[k]),
            "cpa_time_s": float(time[k] + fraction[k] * (time[k + 1] - time[k])),
            "cpa_horizontal_m": float(np.hypot(nearest[k, 0], nearest[k, 1])),
            "cpa_vertical_m": float(nearest[k, 2]),
            "start_range_m": float(np.linalg.norm(relative[0]))}


def sample_intruder(model: EncounterModel | str, rng: np.random.Generator, host_position_0,
                    host_velocity, *, distribution: ModelEncounterDistribution =
                    DEFAULT_MODEL_DISTRIBUTION) -> SampledIntruder:
    """Sample one intruder track from a model and place it against a straight host.

    Draws the geometry (:func:`sample_encounter_geometry`), conditions L on the host's
    altitude band (:func:`layer_for_altitude`, :func:`condition_preset`), samples
    candidate tracks (:func:`sample_bins`, :func:`dediscretize`,
    :func:`integrate_tracks` without the ground check), draws each candidate's course
    (:func:`sample_course`), places it (:func:`place_intruder`) and keeps the first
    that stays at or above 0 AGL and starts at least ``min_start_range_m`` from the host.
    Every random number comes from ``rng``, so a seed reproduces the encounter.

    Parameters
    ----------
    model : EncounterModel or str
    rng : numpy.random.Generator
    host_position_0 : array (3,)
        Host position at t = 0 [m, ENU]; up is its altitude AGL.
    host_velocity : array (3,)
        Constant (unavoided) host velocity [m/s].
    distribution : ModelEncounterDistribution

    Returns
    -------
    SampledIntruder

    Raises
    ------
    EvadeError
        If no acceptable track is found within ``max_geometries`` geometries.
    """
    model = _as_model(model)
    rng = _check_rng(rng)
    host_position_0 = _vector3("host_position_0", host_position_0)
    host_velocity = _vector3("host_velocity", host_velocity)
    config = distribution
    candidates = 0
    for geometry_draw in range(1, config.max_geometries + 1):
        geometry = sample_encounter_geometry(
            rng, lambda t: host_position_0[2] + host_velocity[2] * t, distribution=config)
        host_at = host_position_0 + geometry.t_ca_s * host_velocity
        n_steps = math.ceil(geometry.t_ca_s + config.after_ca_s)
        layer = None
        fixed = {}
        if config.condition_layer and model.has("L"):
            layer = layer_for_altitude(model, host_at[2] + geometry.vmd_m)
            fixed = {"L": layer}
        for _ in range(config.max_batches):
            batch = config.candidates_per_batch
            candidates += batch
            preset = condition_preset(model, fixed, batch, rng, prior=config.prior)
            sampled = sample_bins(model, batch, n_steps, rng, preset=preset, prior=config.prior)
            values = dediscretize(model, sampled.bins, rng)
            drift = None if model.has("v") else sample_balloon_drift(
                rng, batch, config.balloon_drift_speed_m_s)
            tracks = integrate_tracks(model, values, drift_velocity_enu=drift,
                                      check_ground=False)
            for j, index in enumerate(tracks.kept):
                _, velocity_ca = _state_at(tracks.time, tracks.position[j], tracks.velocity[j],
                                           geometry.t_ca_s)
                speed_ca = math.hypot(velocity_ca[0], velocity_ca[1])
                course = sample_course(rng, speed_ca, host_velocity,
                                       weighting=config.course_weighting)
                if math.hypot(speed_ca * math.cos(course) - host_velocity[0],
                              speed_ca * math.sin(course) - host_velocity[1]) < 1e-9:
                    continue  # no relative motion: the miss direction is undefined
                time, position, velocity = place_intruder(
                    tracks.time, tracks.position[j], tracks.velocity[j], host_at, host_velocity,
                    geometry.t_ca_s, geometry.hmd_m, geometry.vmd_m, geometry.side, course)
                if np.any(position[:, 2] < 0):
                    continue
                approach = closest_approach(time, position, host_position_0, host_velocity)
                if approach["start_range_m"] < config.min_start_range_m:
                    continue
                variables = _record(model, geometry, course, layer, sampled, values, index,
                                    drift, approach, candidates, geometry_draw)
                return SampledIntruder(time, position, velocity, variables,
                                       sampled.bins[index].copy())
    raise EvadeError(f"{model.name}: no acceptable intruder track after "
                     f"{config.max_geometries} geometries ({candidates} candidate tracks)")


def _record(model, geometry, course, layer, sampled, values, index, drift, approach,
            candidates, geometry_draws) -> dict:
    record = {"model": model.name, "t_ca_s": geometry.t_ca_s, "hmd_m": geometry.hmd_m,
              "vmd_m": geometry.vmd_m, "side": geometry.side, "course_rad": course,
              "layer": layer}
    for i, name in enumerate(model.variables):
        record[f"initial_bin_{name}"] = int(sampled.bins[index, 0, i])
        unit = UNITS.get(name)
        key = f"initial_{name}_{unit}" if unit and unit != "index" else f"initial_{name}"
        record[key] = float(values[index, 0, i])
    if drift is not None:
        record["drift_speed_m_s"] = float(np.hypot(*drift[index]))
    record["zero_column_draws"] = int(sampled.zero_column_draws[index])
    record["candidates"] = int(candidates)
    record["geometry_draws"] = int(geometry_draws)
    record.update(approach)
    return record


# --------------------------------------------------------------------------------------
# Benchmark
# --------------------------------------------------------------------------------------
def bench_sampling(model: str = "paraglider", n_tracks: int = 1000, duration_s: int = 120,
                   seed: int = 0) -> dict:
    """Wall-clock time of sampling, dediscretizing and integrating a batch of tracks.

    The kernel is compiled (or loaded from the cache) by a warm-up call first.

    Returns
    -------
    dict
        ``sample_s``, ``dediscretize_s``, ``integrate_s``, ``total_s`` [s] and ``kept``.
    """
    rng = np.random.default_rng(seed)
    sample_bins(model, 2, 2, rng)
    start = _time.perf_counter()
    bins = sample_bins(model, n_tracks, duration_s, rng).bins
    sampled = _time.perf_counter()
    values = dediscretize(model, bins, rng)
    continuous = _time.perf_counter()
    loaded = _as_model(model)
    drift = None if loaded.has("v") else sample_balloon_drift(rng, n_tracks)
    tracks = integrate_tracks(loaded, values, drift_velocity_enu=drift)
    end = _time.perf_counter()
    return {"model": loaded.name, "n_tracks": n_tracks, "duration_s": duration_s,
            "sample_s": sampled - start, "dediscretize_s": continuous - sampled,
            "integrate_s": end - continuous, "total_s": end - start,
            "kept": int(tracks.kept.size)}
