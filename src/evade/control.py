"""The explicit tracking law of eq. (7): ``u = u* + K (y* - y)``.

The MPC planner supplies the planned input ``u*`` and the planned output
``y*`` (the planning model stepped from the measured state, Fig. 1); the
tracking law corrects ``u*`` for the deviation of the measured output ``y``
of the plant and saturates the result onto the admissible inputs (eq. 6).

``K`` (m, n) is a discrete LQR gain about a trim flight that feeds back the
planning coordinates only (:func:`tracking_gain`). Two linearisations of the
plant are available: the composite one-control-period map
``y_next = output(advance(lift(y), u))`` in planning coordinates
(:func:`linearize_plant`; for :class:`~evade.vehicles.plant.MatchedPlant` it
equals the Jacobians of eq. (1)), and the plant's own one-period map in its
full state (:func:`linearize_plant_state`).

Default weights (declared on the planning model, ``tracking_state_weights``
and ``tracking_input_weights``; for the R-50 model, chosen), per
control period, Bryson-style ``1 / (acceptable deviation)^2``; planning state
order ``[x, y, z, vx, vy, vz, ax, ay, psi]``, input order ``[ax_cmd, ay_cmd,
vz_cmd, yaw_rate_cmd]``:

================  =====================  ==================
quantity          acceptable deviation   weight
================  =====================  ==================
x, y, z           0.5 m                  4 1/m^2
vx, vy, vz        1 m/s                  1 s^2/m^2
ax, ay            4 m/s^2                1/16 s^4/m^2
psi               0.2 rad                25 1/rad^2
ax_cmd, ay_cmd    8 m/s^2                1/64 s^4/m^2
vz_cmd            4 m/s                  1/16 s^2/m^2
yaw_rate_cmd      0.5 rad/s              4 s^2/rad^2
================  =====================  ==================

With the 40 ms period this gives closed-loop time constants of about 0.5 s
(matched plant) to 0.6 s (R-50 plant) for the slowest mode, slower than the
vehicle's 0.25 s acceleration lag.

Which linearisation the gain is designed on matters for the R-50 plant; see
:func:`tracking_gain` (default: LQR restricted to output feedback on the
plant's full state, which keeps the real loop stable).
"""

from __future__ import annotations

import math

import numpy as np

from ._jit import kernel
from .vehicles.base import model_project


def lqr_gain(A, B, Q, R) -> np.ndarray:
    """Discrete-time LQR gain ``K`` (m, n) of ``x+ = A x + B u``.

    Minimises ``sum x^T Q x + u^T R u``; the optimal regulator is
    ``u = -K x``, i.e. in the tracking form of eq. (7) ``u = u* + K (y* - y)``.
    Solved with :func:`scipy.linalg.solve_discrete_are`.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    Q = np.asarray(Q, dtype=float)
    R = np.asarray(R, dtype=float)
    import scipy.linalg  # here, not at the top: a run whose gain is cached never needs scipy

    P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def _wrapped_difference(a, b, heading_index):
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    if heading_index is not None and heading_index >= 0:
        d[heading_index] = (d[heading_index] + np.pi) % (2.0 * np.pi) - np.pi
    return d


def linearize_plant(plant, y_trim, u_trim, eps: float = 1e-5):
    """Jacobians of the one-period map ``y+ = output(advance(lift(y), u))``.

    Central finite differences with step ``eps`` (in the units of each state
    and input) about the trim ``(y_trim (n,), u_trim (m,))``; the heading
    difference is wrapped. Set-up code, evaluated in Python.

    Returns ``(A (n, n), B (n, m))`` in planning coordinates.
    """
    y_trim = np.asarray(y_trim, dtype=float)
    u_trim = np.asarray(u_trim, dtype=float)
    heading = getattr(plant.planning, "heading_index", None)

    def one_period(y, u):
        return plant.output(plant.advance(plant.lift(y), u))

    n = y_trim.size
    m = u_trim.size
    A = np.empty((n, n))
    B = np.empty((n, m))
    for j in range(n):
        dy = np.zeros(n)
        dy[j] = eps
        A[:, j] = _wrapped_difference(one_period(y_trim + dy, u_trim),
                                      one_period(y_trim - dy, u_trim), heading) / (2 * eps)
    for j in range(m):
        du = np.zeros(m)
        du[j] = eps
        B[:, j] = _wrapped_difference(one_period(y_trim, u_trim + du),
                                      one_period(y_trim, u_trim - du), heading) / (2 * eps)
    return A, B


def linearize_plant_state(plant, y_trim, u_trim, eps: float = 1e-5):
    """Jacobians of the plant in its own state about the trim ``lift(y_trim)``.

    Central finite differences with step ``eps`` of one control period of
    ``advance`` (input ``u`` held, no wind), of ``output`` and of ``lift``.
    Set-up code, evaluated in Python.

    Returns ``(A (N, N), B (N, m), C (n, N), L (N, n))``: ``x+ ~ A x + B u``,
    ``y ~ C x`` and ``x_trim(y) ~ L y`` (deviations), ``N`` plant states,
    ``n`` planning states, ``m`` inputs.
    """
    y_trim = np.asarray(y_trim, dtype=float)
    u_trim = np.asarray(u_trim, dtype=float)
    x_trim = plant.lift(y_trim)
    N, n, m = x_trim.size, y_trim.size, u_trim.size
    A = np.empty((N, N))
    B = np.empty((N, m))
    C = np.empty((n, N))
    L = np.empty((N, n))
    for j in range(N):
        dx = np.zeros(N)
        dx[j] = eps
        A[:, j] = (plant.advance(x_trim + dx, u_trim)
                   - plant.advance(x_trim - dx, u_trim)) / (2 * eps)
        C[:, j] = (plant.output(x_trim + dx) - plant.output(x_trim - dx)) / (2 * eps)
    for j in range(m):
        du = np.zeros(m)
        du[j] = eps
        B[:, j] = (plant.advance(x_trim, u_trim + du)
                   - plant.advance(x_trim, u_trim - du)) / (2 * eps)
    for j in range(n):
        dy = np.zeros(n)
        dy[j] = eps
        L[:, j] = (plant.lift(y_trim + dy) - plant.lift(y_trim - dy)) / (2 * eps)
    return A, B, C, L


def spectral_radius(M) -> float:
    """Largest eigenvalue modulus of the square matrix ``M``."""
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def output_feedback_cost(K, A, B, C, Q, R, X0):
    """Cost and gradient of the static output feedback ``u = -K C x``.

    ``J(K) = trace(P X0)`` with ``P = Ac^T P Ac + C^T (Q + K^T R K) C`` and
    ``Ac = A - B K C``: the expected LQR cost ``sum y^T Q y + u^T R u`` from an
    initial state of covariance ``X0``. Gradient ``dJ/dK = 2 ((R + B^T P B) K C
    - B^T P A) S C^T`` with ``S = Ac S Ac^T + X0``.

    Returns ``(J, dJ/dK (m, n))``; ``J = inf`` if ``Ac`` is not Schur-stable.
    """
    Ac = A - B @ K @ C
    if spectral_radius(Ac) >= 1.0:
        return np.inf, np.zeros_like(K)
    import scipy.linalg

    CQC = C.T @ (Q + K.T @ R @ K) @ C
    P = scipy.linalg.solve_discrete_lyapunov(Ac.T, CQC)
    S = scipy.linalg.solve_discrete_lyapunov(Ac, X0)
    grad = 2.0 * ((R + B.T @ P @ B) @ K @ C - B.T @ P @ A) @ S @ C.T
    return float(np.trace(P @ X0)), grad


def output_feedback_lqr_gain(A, B, C, Q, R, X0, K0, maxiter: int = 5000) -> np.ndarray:
    """LQR gain restricted to output feedback: ``argmin_K J(K)`` of
    :func:`output_feedback_cost`, from the stabilising initial gain ``K0`` (m, n).

    For ``C = I`` the minimiser is the ordinary LQR gain of :func:`lqr_gain`.
    Solved by L-BFGS with the analytic gradient. ``u = -K C x`` for regulation,
    i.e. ``u = u* + K (y* - y)`` in eq. (7).
    """
    A, B, C, Q, R, X0, K0 = (np.asarray(a, dtype=float) for a in (A, B, C, Q, R, X0, K0))
    shape = K0.shape
    if not np.isfinite(output_feedback_cost(K0, A, B, C, Q, R, X0)[0]):
        raise ValueError("the initial gain K0 does not stabilise (A, B, C)")

    def fun(k):
        J, g = output_feedback_cost(k.reshape(shape), A, B, C, Q, R, X0)
        if not np.isfinite(J):
            return 1e300, np.zeros(k.size)
        return J, g.ravel()

    import scipy.optimize

    result = scipy.optimize.minimize(fun, K0.ravel(), jac=True, method="L-BFGS-B",
                                     options={"maxiter": maxiter, "gtol": 1e-10,
                                              "ftol": 1e-15})
    K = result.x.reshape(shape)
    if not np.isfinite(output_feedback_cost(K, A, B, C, Q, R, X0)[0]):
        raise RuntimeError("output-feedback LQR failed to keep the loop stable")
    return K


HIDDEN_STATE_VARIANCE = 1e-3  # chosen: regularising variance of every plant state in X0


def tracking_gain(plant, velocity=(3.0, 0.0, 0.0), Q=None, R=None, *, method: str = "output",
                  position=(0.0, 0.0, 10.0), eps: float = 1e-5) -> np.ndarray:
    """The gain ``K`` (m, n) of eq. (7) for ``plant`` about steady flight.

    Trims with ``plant.planning.trim(position, velocity)`` (default: the
    paper's 3 m/s cruise at 10 m); ``Q`` (n, n) and ``R`` (m, m) default to the
    diagonals the planning model declares (``tracking_state_weights``,
    ``tracking_input_weights``; module doc).

    ``method``:

    ``"output"`` (default)
        LQR restricted to feedback of the planning coordinates
        (:func:`output_feedback_lqr_gain`) on the plant's own one-period
        linearisation (:func:`linearize_plant_state`), ``X0 = L L^T +
        HIDDEN_STATE_VARIANCE I``. It accounts for the states the planning
        coordinates do not show (attitude rates, flapping, thrust). For
        :class:`~evade.vehicles.plant.MatchedPlant` it is the LQR gain of the
        planning Jacobians.
    ``"composite"``
        :func:`lqr_gain` of :func:`linearize_plant` (the map
        ``output(advance(lift(y), u))``). That map restarts the hidden states
        at trim every period, so for the R-50 plant it badly underestimates
        the input authority; its gain destabilises the real R-50 loop. Kept
        for analysis; equal to the others for the matched plant.
    ``"planning"``
        :func:`lqr_gain` of the planning model's Jacobians at the trim.
    """
    y_trim, u_trim = plant.planning.trim(np.asarray(position, dtype=float),
                                         np.asarray(velocity, dtype=float))
    Q = np.diag(plant.planning.tracking_state_weights) if Q is None else np.asarray(Q, float)
    R = np.diag(plant.planning.tracking_input_weights) if R is None else np.asarray(R, float)
    if method == "composite":
        A, B = linearize_plant(plant, y_trim, u_trim, eps=eps)
        return lqr_gain(A, B, Q, R)
    A_plan, B_plan = plant.planning.jacobians(y_trim, u_trim)
    K_plan = lqr_gain(A_plan, B_plan, Q, R)
    if method == "planning":
        return K_plan
    if method != "output":
        raise ValueError(f"unknown method {method!r}: 'output', 'composite' or 'planning'")
    A, B, C, L = linearize_plant_state(plant, y_trim, u_trim, eps=eps)
    X0 = L @ L.T + HIDDEN_STATE_VARIANCE * np.eye(A.shape[0])
    # Initial guesses: the planning-model gain, and the full-state LQR gain of the
    # plant reduced to the planning coordinates through the trim lift (x ~ L y).
    candidates = [K_plan]
    try:
        K_full = lqr_gain(A, B, C.T @ Q @ C + HIDDEN_STATE_VARIANCE * np.eye(A.shape[0]), R)
        candidates.append(K_full @ L)
    except (np.linalg.LinAlgError, ValueError):
        pass
    costs = [output_feedback_cost(K, A, B, C, Q, R, X0)[0] for K in candidates]
    best = int(np.argmin(costs))
    if not np.isfinite(costs[best]):
        raise RuntimeError("no stabilising initial gain for the output-feedback design")
    return output_feedback_lqr_gain(A, B, C, Q, R, X0, candidates[best])


@kernel
def apply_tracking_law(planning_params, u_plan, y_plan, y_measured, K, heading_index, out):
    """Eq. (7) then eq. (6): ``out = project(u_plan + K (y_plan - y_measured))``.

    Parameters
    ----------
    planning_params : registered planning-model parameter record (for the saturation)
    u_plan : (m,) planned input ``u*``
    y_plan : (n,) planned output ``y*``
    y_measured : (n,) measured output ``y`` (planning coordinates)
    K : (m, n) feedback gain
    heading_index : int, index of the heading state, whose difference is wrapped
        to [-pi, pi); negative for none
    out : (m,) receives the saturated input
    """
    m = u_plan.shape[0]
    n = y_plan.shape[0]
    two_pi = 2.0 * math.pi
    for i in range(m):
        out[i] = u_plan[i]
    for j in range(n):
        e = y_plan[j] - y_measured[j]
        if j == heading_index:
            e = e - two_pi * math.floor((e + math.pi) / two_pi)
        for i in range(m):
            out[i] += K[i, j] * e
    model_project(planning_params, out)


# --- the gain design is costly (0.15-2 s): cache it per plant and trim -----------------

GAIN_CACHE_ENV = "EVADE_GAIN_CACHE_DIR"
"""Folder of the on-disk gain cache (default ``~/.cache/evade/gains``); ``off``
disables it. Entries live under a hash of the package source, like the numba
cache, so any code change starts a fresh cache."""

_GAINS: dict[str, np.ndarray] = {}


def _gain_folder():
    import os
    from pathlib import Path

    from ._jit import _source_hash

    setting = os.environ.get(GAIN_CACHE_ENV)
    if setting is not None and setting.strip().lower() in ("", "0", "off", "none"):
        return None
    root = Path(setting) if setting else Path(
        os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "evade" / "gains"
    return root / _source_hash()


def cached_tracking_gain(plant, velocity, position) -> np.ndarray:
    """:func:`tracking_gain` with default weights, memoised in memory and on disk.

    The key is the plant's class and parameter record and the trim ``velocity``
    (3,) [m/s] and ``position`` (3,) [m]; the value is the very array the
    design returns, so a cached run is identical to an uncached one.
    """
    import hashlib
    import os
    import uuid

    key = repr((type(plant).__module__, type(plant).__qualname__, plant.params,
                tuple(float(v) for v in velocity), tuple(float(p) for p in position)))
    gain = _GAINS.get(key)
    if gain is not None:
        return gain.copy()
    folder = _gain_folder()
    name = hashlib.sha256(key.encode()).hexdigest()[:32] + ".npy"
    if folder is not None:
        try:
            gain = np.load(folder / name, allow_pickle=False)
        except (OSError, ValueError):
            gain = None
    if gain is None:
        gain = tracking_gain(plant, velocity=velocity, position=position)
        if folder is not None:
            try:
                folder.mkdir(parents=True, exist_ok=True)
                temporary = folder / f".{name}.{uuid.uuid4().hex[:8]}.tmp"
                with open(temporary, "wb") as handle:
                    np.save(handle, gain, allow_pickle=False)
                os.replace(temporary, folder / name)
            except OSError:
                pass
    _GAINS[key] = gain
    return gain.copy()

