"""``potential-field``: the paper's implied comparator, eq. (8) acting on the current state only.

The paper's MPC differs from a potential field in one respect it names: "we
optimize over a finite receding horizon, not only for the current time as in
the potential field approach". This strategy is that potential field, built
from the very same repulsive term: while the supervisor of Fig. 2 is in
EVASION, the gradient of ``w_P sum_l P(p - eta_l)`` (eq. 8, EVASION weights, the
critical gain below sigma_a) at the current position and the current intruder
positions, with no horizon, is added as an acceleration to the nominal
course-following command::

    a_rep = -gain * grad_p sum_l w_P P(p - eta_l(now))      [m/s^2]

(its horizontal part to the horizontal-acceleration inputs, its vertical part
times ``vertical_time`` to the climb command), saturated by eq. (6). Between
alerts it flies the nominal course like every strategy. The gain is chosen (1
m/s^2 per unit of cost gradient per metre): with the EVASION gain w_P = 2000 the
push is about 0.5 m/s^2 at 20 m and 3.9 m/s^2 at 10 m, the vehicle's authority.
"""

from __future__ import annotations

from typing import NamedTuple

from .._jit import kernel
from ..cost import proximity_gradient
from ..supervisor import MODE_EVASION
from ..vehicles.base import model_add_horizontal_accel, model_project, model_step
from .base import (
    ALERT_NONE,
    ALERT_RESOLVING,
    REPORT_ALERT,
    REPORT_TIE,
    nominal_plan,
    register_strategy,
)
from .none import no_memory

GAIN = 1.0  # m/s^2 per (cost / m), chosen (module doc)
VERTICAL_TIME = 1.0  # s, chosen: vertical repulsion [m/s^2] to a climb-rate change [m/s]


class PotentialFieldParams(NamedTuple):
    """The repulsive term's cost records and the potential field's constants."""

    evasion: object  # CostParams of EVASION (w_P, G, epsilon of eq. 8)
    critical: object  # CostParams of EVASION below sigma_a
    gain: float  # m/s^2 per (cost / m)
    vertical_time: float  # s
    vertical_input: int  # index of the climb-rate command


@kernel
def potential_field_plan(params, guidance, vehicle, host, k, dt, x0, entered):
    """Nominal course plus the current-state repulsion (module doc)."""
    nominal_plan(guidance, vehicle, host, x0)
    host.report[REPORT_TIE] = 0.0
    if host.mode_state[0] != MODE_EVASION:
        host.report[REPORT_ALERT] = ALERT_NONE
        return
    cost = params.critical if host.mode_state[1] == 1.0 else params.evasion
    pi = vehicle.position_index
    gx = 0.0
    gy = 0.0
    gz = 0.0
    for l in range(host.obstacles.shape[0]):
        if host.valid[l]:
            spread = host.obstacles.shape[2] >= 5
            a, b, c = proximity_gradient(cost, host.obstacles[l, 0, 3] if spread else 0.0,
                                         host.obstacles[l, 0, 4] if spread else 0.0,
                                         host.y[pi[0]] - host.obstacles[l, 0, 0],
                                         host.y[pi[1]] - host.obstacles[l, 0, 1],
                                         host.y[pi[2]] - host.obstacles[l, 0, 2])
            gx += a
            gy += b
            gz += c
    model_add_horizontal_accel(vehicle.planning, host.y, -params.gain * gx, -params.gain * gy,
                               host.U[0], vehicle.accel_inputs)
    host.U[0, params.vertical_input] -= params.gain * params.vertical_time * gz
    model_project(vehicle.planning, host.U[0])
    model_step(vehicle.planning, host.work.X[0], host.U[0], host.work.X[1])
    for i in range(1, host.U.shape[0]):
        model_step(vehicle.planning, host.work.X[i], host.U[i], host.work.X[i + 1])
    host.report[REPORT_ALERT] = ALERT_RESOLVING


def _build(setup) -> PotentialFieldParams:
    vertical = setup.model.climb_input
    return PotentialFieldParams(evasion=setup.costs.evasion, critical=setup.costs.critical,
                                gain=GAIN, vertical_time=VERTICAL_TIME if vertical is not None
                                else 0.0, vertical_input=0 if vertical is None else vertical)


register_strategy("potential-field", PotentialFieldParams, plan=potential_field_plan,
                  build=_build, memory=no_memory, uses_supervisor=True,
                  description="eq. (8) on the current state only (no horizon), the paper's "
                              "implied comparator")
