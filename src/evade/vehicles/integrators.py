"""Generic compiled integrators of continuous plant dynamics.

A plant registers ``derivative(p, x, u, wind, xdot)`` with
:func:`evade.vehicles.base.register_continuous_dynamics`; the integrators here
call it through the generic dispatcher :func:`~evade.vehicles.base.plant_derivative`,
so one compiled integrator serves every registered plant (numba specialises it
per parameter-record class).

Caveat (numba): the on-disk cache of a specialisation of :func:`rk4_advance` is
keyed by this module's source, not by the plant's. After editing a plant's
``derivative`` kernel, delete the ``__pycache__`` folders so it is recompiled.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._jit import kernel
from .base import plant_derivative, register_continuous_dynamics


@kernel
def rk4_advance(params, x, u, wind, dt, n_steps, out):
    """Classical fixed-step 4th-order Runge-Kutta over ``dt`` in ``n_steps`` substeps.

    Integrates ``dx/dt = plant_derivative(params, x, u, wind)`` with the input
    ``u`` and the wind ``wind`` (3,) [m/s] held constant (zero-order hold).

    Parameters
    ----------
    params : registered parameter record of the plant
    x : (n,) initial state
    u : (m,) input, held over the interval
    wind : (3,) wind velocity [m/s], held over the interval
    dt : float, length of the interval [s] (a negative ``dt`` integrates backwards)
    n_steps : int, number of substeps of ``dt / n_steps`` each; ``n_steps < 1``
        leaves the state unchanged
    out : (n,) receives the state at ``t + dt``; may be the same array as ``x``
    """
    n = x.shape[0]
    work = np.empty((5, n))
    k1 = work[0]
    k2 = work[1]
    k3 = work[2]
    k4 = work[3]
    stage = work[4]
    for i in range(n):
        out[i] = x[i]
    if n_steps < 1:
        return
    h = dt / n_steps
    half = 0.5 * h
    sixth = h / 6.0
    for _ in range(n_steps):
        plant_derivative(params, out, u, wind, k1)
        for i in range(n):
            stage[i] = out[i] + half * k1[i]
        plant_derivative(params, stage, u, wind, k2)
        for i in range(n):
            stage[i] = out[i] + half * k2[i]
        plant_derivative(params, stage, u, wind, k3)
        for i in range(n):
            stage[i] = out[i] + h * k3[i]
        plant_derivative(params, stage, u, wind, k4)
        for i in range(n):
            out[i] += sixth * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])


class LinearDynamicsParams(NamedTuple):
    """A linear time-invariant plant ``dx/dt = a x + b u + e wind``.

    ``a`` (n, n), ``b`` (n, m), ``e`` (n, 3) float64 arrays (units of the
    states per second). Registered for :func:`rk4_advance`; useful as a
    reference system (its exact solution is a matrix exponential) and for
    prototyping plants.
    """

    a: np.ndarray
    b: np.ndarray
    e: np.ndarray


@kernel
def linear_derivative(p, x, u, wind, xdot):
    """``xdot[:] = a x + b u + e wind`` of :class:`LinearDynamicsParams`."""
    n = x.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += p.a[i, j] * x[j]
        for j in range(u.shape[0]):
            acc += p.b[i, j] * u[j]
        for j in range(wind.shape[0]):
            acc += p.e[i, j] * wind[j]
        xdot[i] = acc


register_continuous_dynamics(LinearDynamicsParams, derivative=linear_derivative)
