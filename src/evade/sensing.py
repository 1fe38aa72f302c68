"""Obstacle sensing, the "sensor" block of the paper's Fig. 1 (section II.B).

A range-limited sensor on the host reports, at every control step, which bogeys
it sees and a measured position for each of them. The paper simulates a
50 m laser scanner and a hypothetical 100 m vision system (section III.A); both
are given here as :data:`LASER` and :data:`VISION`, noiseless and always
detecting inside their range, as in the paper. Noise and missed detections are
options for robustness studies.

Model, per bogey ``l`` and per call of :func:`detect`:

* detected  iff  ``||eta_l - x_host|| <= max_range``  and  ``U < detection_probability``
  with ``U ~ Uniform[0, 1)`` (independent draws);
* measurement = true position + ``noise_std * N(0, I_3)`` (isotropic Gaussian).

Bogeys are identified by their index ``l = 0 .. B-1``: the sensor reports the
identity of each detection. Data association (deciding which detection belongs
to which track) is out of scope of this package.

Randomness comes from numba's own ``np.random`` generator, which is separate
from NumPy's. Seed it from compiled code with :func:`seed_kernel_rng` at the
start of an encounter to make a run reproducible. :func:`detect` consumes the
same number of draws (one uniform and three normals per bogey) whatever the
geometry and parameters, so two runs with the same seed see common random
numbers even when their sensors differ.

Frame and units: the ENU frame of :mod:`evade.frames`, metres.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._jit import kernel
from .errors import ConfigError, real_number

__all__ = [
    "LASER",
    "PROFILES",
    "VISION",
    "SensorParams",
    "detect",
    "seed_kernel_rng",
    "sensor_profile",
    "validate_sensor_params",
]


class SensorParams(NamedTuple):
    """Parameters of the range-limited obstacle sensor (a compiled-side record).

    Attributes
    ----------
    max_range : float
        Detection range [m], 3-D distance from the host. ``inf`` = unlimited.
    noise_std : float
        Standard deviation of the isotropic Gaussian position noise, per axis [m].
        ``0`` = exact measurements.
    detection_probability : float
        Probability [1] that a bogey inside the range is detected at one step.
    """

    max_range: float
    noise_std: float
    detection_probability: float


LASER = SensorParams(50.0, 0.0, 1.0)
"""The paper's laser scanner: 50 m range, exact, always detects (section III.A)."""

VISION = SensorParams(100.0, 0.0, 1.0)
"""The paper's hypothetical vision system: 100 m range, exact, always detects."""

PROFILES: dict[str, SensorParams] = {"laser": LASER, "vision": VISION}
"""Named sensor profiles accepted by :func:`sensor_profile`."""


def validate_sensor_params(params: SensorParams) -> SensorParams:
    """Check a sensor record and return it with every field as a Python float.

    Parameters
    ----------
    params : SensorParams

    Returns
    -------
    SensorParams
        The same values, as floats.

    Raises
    ------
    evade.errors.ConfigError
        If a value is not a real number, is NaN, ``max_range < 0``,
        ``noise_std`` is negative or infinite, or ``detection_probability`` is
        outside [0, 1].
    """
    values = {}
    for name in SensorParams._fields:
        value = real_number(name, getattr(params, name))
        if math.isnan(value):
            raise ConfigError(name, "must not be NaN")
        values[name] = value
    if values["max_range"] < 0.0:
        raise ConfigError("max_range", f"must be >= 0 m, got {values['max_range']}")
    if values["noise_std"] < 0.0 or math.isinf(values["noise_std"]):
        raise ConfigError("noise_std", f"must be finite and >= 0 m, got {values['noise_std']}")
    p = values["detection_probability"]
    if not 0.0 <= p <= 1.0:
        raise ConfigError("detection_probability", f"must be in [0, 1], got {p}")
    return SensorParams(**values)


def sensor_profile(name: str, **overrides: float) -> SensorParams:
    """A named sensor profile, optionally with some fields replaced, validated.

    Parameters
    ----------
    name : str
        ``"laser"`` (50 m) or ``"vision"`` (100 m), case-insensitive.
    **overrides : float
        Replacement values for fields of :class:`SensorParams`, e.g.
        ``noise_std=0.05`` [m].

    Returns
    -------
    SensorParams

    Raises
    ------
    evade.errors.ConfigError
        For an unknown profile or field name, or an invalid value.

    Examples
    --------
    >>> sensor_profile("laser", detection_probability=0.9)
    SensorParams(max_range=50.0, noise_std=0.0, detection_probability=0.9)
    """
    key = str(name).strip().lower()
    if key not in PROFILES:
        known = ", ".join(sorted(PROFILES))
        raise ConfigError("sensor", f"unknown profile {name!r} (known: {known})")
    for field in overrides:
        if field not in SensorParams._fields:
            known = ", ".join(SensorParams._fields)
            raise ConfigError(field, f"unknown sensor parameter (known: {known})")
    return validate_sensor_params(PROFILES[key]._replace(**overrides))


@kernel
def seed_kernel_rng(seed):
    """Seed numba's ``np.random`` generator (used by every kernel) with ``seed`` [int >= 0]."""
    # numba kernels draw from numba's legacy-API generator (one state per thread)
    np.random.seed(seed)  # noqa: NPY002


@kernel
def detect(params, host_position, bogey_positions, detected, measurements):
    """Range-limited detection of every bogey at one control step.

    Parameters
    ----------
    params : SensorParams
    host_position : ndarray (3,)
        Host position [m], ENU.
    bogey_positions : ndarray (B, 3)
        True bogey positions [m], ENU.
    detected : ndarray (B,) bool, output
        ``True`` where bogey ``l`` is detected.
    measurements : ndarray (B, 3), output
        Measured position [m] of each detected bogey; NaN rows for the others.

    Notes
    -----
    Draws one uniform and three standard normals per bogey on every call,
    whether or not the bogey is in range (see the module docstring).
    """
    r2 = params.max_range * params.max_range
    for l in range(bogey_positions.shape[0]):
        d2 = 0.0
        for j in range(3):
            d = bogey_positions[l, j] - host_position[j]
            d2 += d * d
        u = np.random.random()  # noqa: NPY002 (numba's kernel RNG)
        n0 = np.random.standard_normal()  # noqa: NPY002
        n1 = np.random.standard_normal()  # noqa: NPY002
        n2 = np.random.standard_normal()  # noqa: NPY002
        if d2 <= r2 and u < params.detection_probability:
            detected[l] = True
            measurements[l, 0] = bogey_positions[l, 0] + params.noise_std * n0
            measurements[l, 1] = bogey_positions[l, 1] + params.noise_std * n1
            measurements[l, 2] = bogey_positions[l, 2] + params.noise_std * n2
        else:
            detected[l] = False
            measurements[l, 0] = np.nan
            measurements[l, 1] = np.nan
            measurements[l, 2] = np.nan
