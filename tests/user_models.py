"""Planning models of the kind a user writes, shared by the tests of both solvers.

Each new model type compiles the solvers anew (about 150 s on a cold cache), so the
tests share one model rather than each defining its own.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from evade.vehicles.base import VehicleModel, register_planning_model


class _DiskIntegratorParams(NamedTuple):
    dt: float
    max_accel: float  # m/s^2, radius of the horizontal-acceleration disk
    max_vertical: float  # m/s^2


@njit(cache=True)
def _disk_step(p, x, u, out):
    for a in range(3):
        out[a] = x[a] + p.dt * x[3 + a]
        out[3 + a] = x[3 + a] + p.dt * u[a]


@njit(cache=True)
def _disk_jacobians(p, x, u, A, B):
    A[:, :] = 0.0
    B[:, :] = 0.0
    for i in range(6):
        A[i, i] = 1.0
    for a in range(3):
        A[a, 3 + a] = p.dt
        B[3 + a, a] = p.dt


@njit(cache=True)
def _disk_project(p, u):
    norm = np.sqrt(u[0] * u[0] + u[1] * u[1])
    if norm > p.max_accel:
        u[0] *= p.max_accel / norm
        u[1] *= p.max_accel / norm
    u[2] = min(max(u[2], -p.max_vertical), p.max_vertical)


register_planning_model(_DiskIntegratorParams, step=_disk_step, jacobians=_disk_jacobians,
                        project=_disk_project)


class DiskIntegrator(VehicleModel):
    """A user's double integrator: horizontal accelerations on a disk, the vertical one in
    a box, and none of the optional kernels. The solvers fall back to ``A^T lam`` from the
    Jacobians (no vjp), to the dense second-order expansion and to the numerical tangent
    of the projection."""

    state_names = ("x", "y", "z", "vx", "vy", "vz")
    input_names = ("ax", "ay", "az")
    params = _DiskIntegratorParams(dt=0.05, max_accel=1.5, max_vertical=1.0)
    u_min = np.array([-1.5, -1.5, -1.0])
    u_max = np.array([1.5, 1.5, 1.0])

    def casadi_step(self, x, u):
        import casadi as ca

        dt = self.params.dt
        return ca.vertcat(*(x[a] + dt * x[3 + a] for a in range(3)),
                          *(x[3 + a] + dt * u[a] for a in range(3)))

    def casadi_input_constraints(self, u):
        p = self.params
        return [(u[0] ** 2 + u[1] ** 2, -np.inf, p.max_accel**2),
                (u[2], -p.max_vertical, p.max_vertical)]
