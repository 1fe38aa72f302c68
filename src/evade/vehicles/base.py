"""The interface between vehicle models and the compiled solver and simulator.

A model is two things:

1. A parameter record: a ``typing.NamedTuple`` of floats and float64 arrays.
   Its *class* identifies the model inside numba, so the solver compiles one
   specialisation per model class, inlines the model's kernels, and caches it.
2. Kernels registered for that class with :func:`register_planning_model` or
   :func:`register_plant`. Each kernel is a numba ``njit`` function whose first
   argument is the parameter record.

The compiled solver calls only the generic functions below
(:func:`model_step`, :func:`model_jacobians`, :func:`model_project`, ...),
which dispatch on the class of the parameter record at compile time. A new
vehicle therefore needs no change to the solver: see ``docs`` in the README
("Adding a vehicle") and :mod:`evade.vehicles.planning` for a complete example.
The generic functions are inlined into their callers; a kernel compiled with
:func:`evade._jit.inline_kernel` (``njit(inline="always")``) is inlined too, which
saves the reference counting of its array arguments on every call (the built-in
models do this for the kernels the horizon loops and the RK4 stages call), and an
ordinary ``njit`` kernel is called.

Planning-model kernels (discrete time, one MPC sample ``dt`` per step):

``step(p, x, u, out)``
    ``out[:] = f(x, u)``, eq. (1). ``x`` (n,), ``u`` (m,).
``jacobians(p, x, u, A, B)``
    ``A[:, :] = df/dx`` (n, n), ``B[:, :] = df/du`` (n, m).
``project(p, u)``
    Saturate ``u`` in place onto the admissible input set (eq. 6).
``vjp(p, x, u, lam, gx, gu)`` (optional)
    ``gx[:] = A^T lam``, ``gu[:] = B^T lam``: the products the costate
    recursion needs. Without it the solver forms them from ``jacobians``;
    a model with sparse Jacobians registers it for speed.
``track_velocity(p, x, v, u)`` (optional)
    ``u[:]`` = the input that steers state ``x`` toward the velocity ``v`` (3,)
    [m/s] (before saturation). The velocity-based avoidance strategies
    (ORCA, MVP, bands, ...) fly through it; a model without it flies the MPC only.
``expansion(p, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, W)`` (optional)
    The products of the second-order solver's backward pass:
    ``gx = A^T vx``, ``gu = B^T vx``, ``Hxx = A^T Vxx A`` (n, n),
    ``Huu = B^T Vxx B`` (m, m), ``Hux = B^T Vxx A`` (m, n); ``W`` (n, n) is
    scratch. Without it the solver forms them from ``jacobians`` (dense).
``curvature(p, x, u, vx, Hxx, Huu, Hux)`` (optional)
    The second-order term of the dynamics: add ``sum_i vx_i d2f_i`` (the
    Hessian of ``vx^T f(x, u)``) to ``Hxx`` (n, n), ``Huu`` (m, m) and
    ``Hux`` (m, n), in place. The second-order solver adds it near a solution
    (Newton's method on V, quadratic convergence); without it, or far from a
    solution, it leaves it out (iLQR, a Gauss-Newton-like model: linear
    convergence at a rate set by f's curvature). A model affine in ``x`` and
    ``u`` has none.
``tangent(p, u, g, P, C)`` (optional)
    The constraints of eq. (6) active at an admissible ``u`` (m,) for the
    gradient ``g`` (m,) of an objective: ``P`` (m, m) the orthogonal projector
    onto the directions in which ``u`` may move while every constraint that
    ``-g`` pushes against stays active, ``C`` (m, m) the curvature of those
    constraints weighted by their multiplier estimates (the constraint part of
    the Hessian of the Lagrangian; zero for flat faces); returns True when a
    constraint is active. Without it the solver differentiates ``project``
    numerically (exact for boxes; the curvature of a curved boundary is then
    left out, which slows convergence along it but not its limit).
``add_horizontal_accel(p, x, ax, ay, u)`` (optional)
    Add a world-frame horizontal acceleration demand ``(ax, ay)`` [m/s^2] to the
    input ``u`` in place, at state ``x`` (the tie-break's seed and the
    potential field push this way). Without it the demand is added to the
    model's two ``accel_inputs`` (inputs that are world-frame accelerations).

Plant kernels (the simulated vehicle, advanced over one control period):

``advance(p, x, u, wind, out)``
    ``out[:]`` = plant state one control period after ``x`` with the input
    ``u`` (in planning-input coordinates) held and the wind ``wind`` (3,) [m/s].
``output(p, x, y)``
    ``y[:]`` = the measured state in planning-model coordinates (eq. 2).
``lift(p, y, x)``
    ``x[:]`` = a plant state at trim consistent with the planning state ``y``.

Caveat (a numba limitation): the on-disk cache of a solver specialisation is
keyed by the source of the solver module, not of the model. After editing a
custom model's kernels, delete the ``__pycache__`` folders (or the
``NUMBA_CACHE_DIR``) so they are recompiled.
"""

from __future__ import annotations

from numba.extending import overload

_PLANNING_KERNELS: dict[type, dict] = {}
_PLANT_KERNELS: dict[type, dict] = {}

_DERIVATIVE_KERNELS: dict[type, dict] = {}


def register_planning_model(params_class, *, step, jacobians, project, vjp=None,
                            track_velocity=None, expansion=None, curvature=None,
                            tangent=None, add_horizontal_accel=None):
    """Register the compiled kernels of a planning model (see module docstring).

    Parameters
    ----------
    params_class : NamedTuple subclass, the model's parameter record type
    step, jacobians, project : numba njit functions with the signatures above
    vjp : optional numba njit function, the costate products (module docstring)
    track_velocity : optional numba njit function, velocity tracking (module docstring)
    expansion : optional numba njit function, the backward-pass products of the
        second-order solver (module docstring)
    curvature : optional numba njit function, the second-order term of the dynamics
        (module docstring)
    tangent : optional numba njit function, the active input constraints (module docstring)
    add_horizontal_accel : optional numba njit function, a horizontal acceleration demand
        as inputs (module docstring)
    """
    _check_params_class(params_class)
    _PLANNING_KERNELS[params_class] = {"step": step, "jacobians": jacobians, "project": project,
                                       "vjp": vjp, "track_velocity": track_velocity,
                                       "expansion": expansion, "curvature": curvature,
                                       "tangent": tangent,
                                       "add_horizontal_accel": add_horizontal_accel}


def register_plant(params_class, *, advance, output, lift):
    """Register the compiled kernels of a simulation plant (see module docstring)."""
    _check_params_class(params_class)
    _PLANT_KERNELS[params_class] = {"advance": advance, "output": output, "lift": lift}


def register_continuous_dynamics(params_class, *, derivative):
    """Register ``derivative(p, x, u, wind, xdot)``: ``xdot[:] = dx/dt`` of a plant.

    Used by the generic integrators of :mod:`evade.vehicles.integrators`.
    """
    _check_params_class(params_class)
    _DERIVATIVE_KERNELS[params_class] = {"derivative": derivative}


def _check_params_class(params_class):
    if not (isinstance(params_class, type) and issubclass(params_class, tuple)
            and hasattr(params_class, "_fields")):
        raise TypeError(f"{params_class!r} must be a typing.NamedTuple subclass")


def _only_compiled(name):
    raise TypeError(f"{name} is only callable from compiled code")


def _kernels_of(registry, params):
    """The kernels registered for the numba type ``params`` of a parameter record (None
    when its class registered none)."""
    return registry.get(getattr(params, "instance_class", None))


def _dispatcher(registry, name, arity):
    """A generic function of ``params`` and ``arity`` more arguments whose numba
    implementation is the registered kernel ``name`` (none when the model registered
    no such kernel: an optional one).

    The implementation is inlined at the numba IR level (the reason for the fixed
    arity: numba does not inline a ``*args`` function): the kernels are called once
    per horizon step or integration stage, and each call of a function with array
    arguments counts references to them.
    """
    def target(params):
        kernels = _kernels_of(registry, params)
        return None if kernels is None else kernels.get(name)

    # numba requires the generic function, its typing function and the implementation
    # to have the same arguments.
    if arity == 1:
        def generic(params, a):
            _only_compiled(name)

        def resolve(params, a):
            kernel = target(params)
            return None if kernel is None else lambda params, a: kernel(params, a)
    elif arity == 2:
        def generic(params, a, b):
            _only_compiled(name)

        def resolve(params, a, b):
            kernel = target(params)
            return None if kernel is None else lambda params, a, b: kernel(params, a, b)
    elif arity == 3:
        def generic(params, a, b, c):
            _only_compiled(name)

        def resolve(params, a, b, c):
            kernel = target(params)
            return None if kernel is None else (
                lambda params, a, b, c: kernel(params, a, b, c))
    elif arity == 4:
        def generic(params, a, b, c, d):
            _only_compiled(name)

        def resolve(params, a, b, c, d):
            kernel = target(params)
            return None if kernel is None else (
                lambda params, a, b, c, d: kernel(params, a, b, c, d))
    else:
        raise ValueError(f"arity {arity} not supported")
    generic.__name__ = f"model_{name}"
    overload(generic, inline="always")(resolve)
    return generic


model_step = _dispatcher(_PLANNING_KERNELS, "step", 3)
model_jacobians = _dispatcher(_PLANNING_KERNELS, "jacobians", 4)
model_project = _dispatcher(_PLANNING_KERNELS, "project", 1)
model_track_velocity = _dispatcher(_PLANNING_KERNELS, "track_velocity", 3)
plant_advance = _dispatcher(_PLANT_KERNELS, "advance", 4)
plant_output = _dispatcher(_PLANT_KERNELS, "output", 2)
plant_lift = _dispatcher(_PLANT_KERNELS, "lift", 2)
plant_derivative = _dispatcher(_DERIVATIVE_KERNELS, "derivative", 4)


def model_add_horizontal_accel(params, x, ax, ay, u, accel_inputs):
    """``u`` += the inputs of a horizontal acceleration ``(ax, ay)`` [m/s^2] at state ``x``
    (compiled code only; ``accel_inputs``: the model's two world-frame acceleration inputs,
    used when the model registers no ``add_horizontal_accel``)."""
    _only_compiled("model_add_horizontal_accel")


@overload(model_add_horizontal_accel, inline="always")
def _resolve_add_horizontal_accel(params, x, ax, ay, u, accel_inputs):
    kernels = _kernels_of(_PLANNING_KERNELS, params)
    if kernels is None:
        return None
    target = kernels.get("add_horizontal_accel")
    if target is not None:
        def implementation(params, x, ax, ay, u, accel_inputs):
            target(params, x, ax, ay, u)
        return implementation

    def world_frame(params, x, ax, ay, u, accel_inputs):
        u[accel_inputs[0]] += ax
        u[accel_inputs[1]] += ay
    return world_frame


def model_vjp(params, x, u, lam, gx, gu, A, B):
    """``gx = A^T lam``, ``gu = B^T lam`` (compiled code only; ``A``, ``B`` are scratch)."""
    _only_compiled("model_vjp")


@overload(model_vjp, inline="always")
def _resolve_vjp(params, x, u, lam, gx, gu, A, B):
    kernels = _kernels_of(_PLANNING_KERNELS, params)
    if kernels is None:
        return None
    vjp = kernels["vjp"]
    jacobians = kernels["jacobians"]
    if vjp is not None:
        def implementation(params, x, u, lam, gx, gu, A, B):
            vjp(params, x, u, lam, gx, gu)
        return implementation

    def dense(params, x, u, lam, gx, gu, A, B):
        jacobians(params, x, u, A, B)
        for c in range(A.shape[1]):
            acc = 0.0
            for i in range(A.shape[0]):
                acc += A[i, c] * lam[i]
            gx[c] = acc
        for j in range(B.shape[1]):
            acc = 0.0
            for i in range(B.shape[0]):
                acc += B[i, j] * lam[i]
            gu[j] = acc
    return dense


def model_expansion(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, A, B, W):
    """The backward-pass products of ``expansion`` (compiled code only; ``A``, ``B``,
    ``W`` are scratch for the dense fallback)."""
    _only_compiled("model_expansion")


@overload(model_expansion, inline="always")
def _resolve_expansion(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, A, B, W):
    kernels = _kernels_of(_PLANNING_KERNELS, params)
    if kernels is None:
        return None
    expansion = kernels.get("expansion")
    jacobians = kernels["jacobians"]
    if expansion is not None:
        def implementation(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, A, B, W):
            expansion(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, W)
        return implementation

    def dense(params, x, u, vx, Vxx, gx, gu, Hxx, Huu, Hux, A, B, W):
        jacobians(params, x, u, A, B)
        n = A.shape[0]
        m = B.shape[1]
        for c in range(n):  # W = Vxx A
            for i in range(n):
                acc = 0.0
                for r in range(n):
                    acc += Vxx[i, r] * A[r, c]
                W[i, c] = acc
        for c in range(n):
            acc = 0.0
            for i in range(n):
                acc += A[i, c] * vx[i]
            gx[c] = acc
            for r in range(n):
                acc = 0.0
                for i in range(n):
                    acc += A[i, r] * W[i, c]
                Hxx[r, c] = acc
            for j in range(m):
                acc = 0.0
                for i in range(n):
                    acc += B[i, j] * W[i, c]
                Hux[j, c] = acc
        for j in range(m):
            acc = 0.0
            for i in range(n):
                acc += B[i, j] * vx[i]
            gu[j] = acc
            for b in range(m):
                acc = 0.0
                for i in range(n):
                    row = 0.0
                    for r in range(n):
                        row += Vxx[i, r] * B[r, b]
                    acc += B[i, j] * row
                Huu[j, b] = acc
    return dense


def model_curvature(params, x, u, vx, Hxx, Huu, Hux):
    """Add the second-order term of the dynamics, ``curvature`` (compiled code only;
    nothing when the model registered none)."""
    _only_compiled("model_curvature")


@overload(model_curvature, inline="always")
def _resolve_curvature(params, x, u, vx, Hxx, Huu, Hux):
    kernels = _kernels_of(_PLANNING_KERNELS, params)
    if kernels is None:
        return None
    curvature = kernels.get("curvature")
    if curvature is not None:
        def implementation(params, x, u, vx, Hxx, Huu, Hux):
            curvature(params, x, u, vx, Hxx, Huu, Hux)
        return implementation

    def none(params, x, u, vx, Hxx, Huu, Hux):
        pass
    return none


def model_tangent(params, u, g, scale, P, C, w, z):
    """The active input constraints of ``tangent`` (compiled code only; ``scale`` (m,)
    is the typical input magnitude, ``w``, ``z`` (m,) scratch for the fallback)."""
    _only_compiled("model_tangent")


@overload(model_tangent, inline="always")
def _resolve_tangent(params, u, g, scale, P, C, w, z):
    kernels = _kernels_of(_PLANNING_KERNELS, params)
    if kernels is None:
        return None
    tangent = kernels.get("tangent")
    project = kernels["project"]
    if tangent is not None:
        def implementation(params, u, g, scale, P, C, w, z):
            return tangent(params, u, g, P, C)
        return implementation

    def numerical(params, u, g, scale, P, C, w, z):
        # P = the Jacobian of the projection at a point just outside the set along
        # the scaled steepest descent (an epsilon-active set in the manner of
        # Bertsekas' projected Newton method): 0/1 on a box, the tangent projector
        # on a smooth boundary; C = 0 (the curvature is not recovered).
        m = u.shape[0]
        P[:, :] = 0.0
        C[:, :] = 0.0
        for j in range(m):
            P[j, j] = 1.0
        size = 0.0
        for j in range(m):
            size = max(size, abs(scale[j] * g[j]))
        if not (size > 0.0 and np.isfinite(size)):
            return False
        tau = 1e-6 / size
        for j in range(m):
            w[j] = u[j] - tau * scale[j] * scale[j] * g[j]
            z[j] = w[j]
        project(params, z)
        moved = False
        for j in range(m):
            if z[j] != w[j]:
                moved = True
        if not moved:
            return False
        for j in range(m):
            h = 1e-9 * scale[j]
            for i in range(m):
                z[i] = w[i]
            z[j] += h
            project(params, z)
            for i in range(m):
                P[i, j] = z[i]
                z[i] = w[i]
            z[j] -= h
            project(params, z)
            for i in range(m):
                P[i, j] = (P[i, j] - z[i]) / (2.0 * h)
        for i in range(m):
            for j in range(i + 1, m):
                average = 0.5 * (P[i, j] + P[j, i])
                P[i, j] = average
                P[j, i] = average
        return True
    return numerical


def planning_kernels(params_class) -> dict:
    """The registered planning kernels of ``params_class`` (KeyError if none)."""
    return _PLANNING_KERNELS[params_class]


def plant_kernels(params_class) -> dict:
    """The registered plant kernels of ``params_class`` (KeyError if none)."""
    return _PLANT_KERNELS[params_class]


# --- Python-side access to the compiled kernels (for the API and the tests) ---

import numpy as np  # noqa: E402

from .._jit import kernel  # noqa: E402


@kernel
def _call_step(params, x, u, out):
    model_step(params, x, u, out)


@kernel
def _call_jacobians(params, x, u, A, B):
    model_jacobians(params, x, u, A, B)


@kernel
def _call_project(params, u):
    model_project(params, u)


@kernel
def _call_vjp(params, x, u, lam, gx, gu, A, B):
    model_vjp(params, x, u, lam, gx, gu, A, B)


@kernel
def _call_advance(params, x, u, wind, out):
    plant_advance(params, x, u, wind, out)


@kernel
def _call_output(params, x, y):
    plant_output(params, x, y)


@kernel
def _call_lift(params, y, x):
    plant_lift(params, y, x)


class VehicleModel:
    """Base of the Python-side planning models.

    A subclass provides ``params`` (its registered NamedTuple), the names and
    units of its states and inputs, ``position_index`` and ``velocity_index``
    (which states hold the position [m] and velocity [m/s]), ``u_min`` and
    ``u_max`` (a box enclosing the admissible inputs), ``trim(position,
    velocity)`` and, for the IPOPT reference, ``casadi_step`` and
    ``casadi_input_constraints``. Its defaults live on the class too:
    ``input_weights`` (R of eq. 5 per mode), ``tracking_state_weights`` and
    ``tracking_input_weights`` (the LQR of eq. 7), ``accel_inputs`` (the two
    horizontal-acceleration inputs the tie-break seeds) and ``climb_input``.
    """

    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    position_index: tuple[int, int, int] = (0, 1, 2)
    velocity_index: tuple[int, int, int] = (3, 4, 5)
    heading_index: int | None = None
    accel_inputs: tuple[int, int] = (0, 1)  # the inputs that command horizontal acceleration
    climb_input: int | None = 2  # the input that commands the vertical speed (None: none)
    # inputs coupled by the admissible set of eq. (6) share a number (None: all coupled);
    # the gradient method's diagonal preconditioner scales each group alike
    input_groups: tuple[int, ...] | None = None
    input_weights: dict = {}  # mode name -> diag R of eq. (5) (None in CostWeights uses it)
    tracking_state_weights: tuple = ()  # diag Q of the LQR gain of eq. (7)
    tracking_input_weights: tuple = ()  # diag R of the LQR gain of eq. (7)

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    def step(self, x, u) -> np.ndarray:
        """``f(x, u)`` (n,) from state ``x`` (n,) and input ``u`` (m,)."""
        out = np.empty(self.n_states)
        _call_step(self.params, _vec(x, self.n_states), _vec(u, self.n_inputs), out)
        return out

    def jacobians(self, x, u) -> tuple[np.ndarray, np.ndarray]:
        """``(df/dx, df/du)``, shapes (n, n) and (n, m)."""
        A = np.empty((self.n_states, self.n_states))
        B = np.empty((self.n_states, self.n_inputs))
        _call_jacobians(self.params, _vec(x, self.n_states), _vec(u, self.n_inputs), A, B)
        return A, B

    def vjp(self, x, u, lam) -> tuple[np.ndarray, np.ndarray]:
        """``(A^T lam (n,), B^T lam (m,))`` as the costate recursion computes them."""
        gx = np.empty(self.n_states)
        gu = np.empty(self.n_inputs)
        A = np.empty((self.n_states, self.n_states))
        B = np.empty((self.n_states, self.n_inputs))
        _call_vjp(self.params, _vec(x, self.n_states), _vec(u, self.n_inputs),
                  _vec(lam, self.n_states), gx, gu, A, B)
        return gx, gu

    def project(self, u) -> np.ndarray:
        """The saturated copy of ``u`` (m,) (eq. 6)."""
        u = _vec(u, self.n_inputs).copy()
        _call_project(self.params, u)
        return u


class Plant:
    """Base of the Python-side simulation plants (see the module docstring)."""

    n_states: int = 0
    state_names: tuple[str, ...] = ()

    def advance(self, x, u, wind=(0.0, 0.0, 0.0)) -> np.ndarray:
        """The plant state one control period after ``x`` with input ``u`` held."""
        out = np.empty(self.n_states)
        _call_advance(self.params, _vec(x, self.n_states), np.asarray(u, dtype=float),
                      np.asarray(wind, dtype=float), out)
        return out

    def output(self, x) -> np.ndarray:
        """The measured state in planning-model coordinates (eq. 2)."""
        y = np.empty(self.planning.n_states)
        _call_output(self.params, _vec(x, self.n_states), y)
        return y

    def lift(self, y) -> np.ndarray:
        """A plant state at trim consistent with the planning state ``y``."""
        x = np.empty(self.n_states)
        _call_lift(self.params, np.asarray(y, dtype=float), x)
        return x


def _vec(a, n) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"expected a vector of shape ({n},), got {a.shape}")
    return a
