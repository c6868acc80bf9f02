"""The compiled engine: the rig's per-update sequence, written once, and a whole run.

One control update of the rig, after the controller has given its torque u, is
:func:`period`: the monitor (:func:`monitor`), the actuator input and the delay line,
the record of the update, the disturbance, and the period's m samples (the plant's
steps, the sensors' readings). Both drivers call it:

- :func:`run_compiled` runs a whole run of one sample of a built-in controller (a
  ``KernelController`` that declares ``kernel_code``) as one numba call (:func:`_run`):
  the controller's kernel, its Caputo memories, then :func:`period`;
- :class:`Loop` holds one sample's records for a Python controller (a plug-in, the
  Gymnasium environment's policy): ``sim.closed_loop.run_loop`` calls ``update`` in Python,
  then :meth:`Loop.period`, the same compiled function.

The plant is whatever its ``engine_arrays()`` gives (``plant/interface.py``): MuJoCo's own
``mj_step``/``mj_forward`` called from the compiled code on the plant's ``MjData`` (the
lumped plant and the N-segment beam), or the reduced models' exact and PECE steps.
``NUMBA_DISABLE_JIT=1`` runs the very same functions as Python (``tests/sim/test_paths.py``).

Status codes: :data:`OK`, :data:`DIVERGED`, :data:`BREACHED`, and the two stepper
divergences :data:`CONTROLLER_NONFINITE` (the controller's derivative sum overflows) and
:data:`PLANT_NONFINITE` (the fractional plant's right-hand side is not finite).
"""

from __future__ import annotations

import ctypes
import math
import os
from typing import NamedTuple

import mujoco
import numpy as np

from slfm_mujoco.control import (
    dsc,
    lqr,
    output_dsc,
    output_proposed,
    output_smc,
    proposed,
    rl,
    smc,
    state_feedback,
)
from slfm_mujoco.control.kernel import (
    DSC,
    DSC_Y,
    PROPOSED,
    PROPOSED_Y,
    RL,
    SMC,
    SMC_Y,
    STATE_FEEDBACK,
    CtrlArrays,
    KernelController,
    nan_guard,
)
from slfm_mujoco.fractional import memory
from slfm_mujoco.jit import load, njit
from slfm_mujoco.plant import sensors
from slfm_mujoco.plant.beam import tip_in_hub
from slfm_mujoco.plant.friction import at_rest, holds, resting_torque, sliding_torque
from slfm_mujoco.plant.interface import BEAM, FRACTIONAL, MUJOCO, PlantArrays
from slfm_mujoco.plant.reduced_plants import exact_steps, friction_steps, linear_rhs
from slfm_mujoco.plant.rig import RigParams
from slfm_mujoco.plant.sensors import CODES, DC_MOTOR, IDEAL, rig_vector

# numba (or a one-line error naming the fix) once this module's imports are in: their
# kernels become dispatchers before this module's own are made.
numba = load()
types, cgutils, intrinsic = numba.types, numba.core.cgutils, numba.extending.intrinsic
from llvmlite import binding as llvm  # noqa: E402 - numba's own, loaded with it

OK, DIVERGED, BREACHED, CONTROLLER_NONFINITE, PLANT_NONFINITE = range(5)
STATUS = ("ok", "diverged", "barrier_breach", "diverged", "diverged")
"""The run's status of each code."""
DIVERGENCE_LIMIT = 1e6
"""|x_i| [rad, rad/s] or |u| [N·m] above this counts as diverged (long before overflow)."""

_LIBRARY = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")
_VOID4 = (ctypes.c_void_p,) * 4

if numba.config.DISABLE_JIT:  # plain Python: MuJoCo's C functions through ctypes
    _lib = ctypes.CDLL(_LIBRARY)
    _mj_step, _mj_forward, _mj_mulM, _mj_solveM = (
        _lib.mj_step,
        _lib.mj_forward,
        _lib.mj_mulM,
        _lib.mj_solveM,
    )
    for _fn, _args in (
        (_mj_step, _VOID4[:2]),
        (_mj_forward, _VOID4[:2]),
        (_mj_mulM, _VOID4),
        (_mj_solveM, (*_VOID4, ctypes.c_int)),
    ):
        _fn.argtypes, _fn.restype = _args, None

    def _address(addr):
        """The pointer of an integer address."""
        return ctypes.c_void_p(int(addr))
else:  # compiled: the same functions, linked by name from MuJoCo's library
    llvm.load_library_permanently(_LIBRARY)
    _vp = types.voidptr
    _mj_step = types.ExternalFunction("mj_step", types.void(_vp, _vp))
    _mj_forward = types.ExternalFunction("mj_forward", types.void(_vp, _vp))
    _mj_mulM = types.ExternalFunction("mj_mulM", types.void(_vp, _vp, _vp, _vp))
    _mj_solveM = types.ExternalFunction("mj_solveM", types.void(_vp, _vp, _vp, _vp, types.int32))

    @intrinsic
    def _address(typingctx, addr):
        """The pointer of an integer address (an ``MjModel``'s, ``MjData``'s or array's)."""

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return types.voidptr(addr), codegen


class RigArrays(NamedTuple):
    """One run's rig as the compiled loop reads it (:func:`rig_arrays`)."""

    exact: bool
    """The controller reads the true state."""
    velocity: int
    """``EXACT``, ``HPF`` or ``OBSERVER`` (:mod:`slfm_mujoco.plant.sensors`)."""
    actuator: int
    """``IDEAL``, ``TORQUE`` or ``DC_MOTOR`` (:mod:`slfm_mujoco.plant.sensors`)."""
    delay: int
    """d, the computation delay [samples] (the length of ``LoopState.line``; 0: none)."""
    gain: float
    """k, the factor on the controller's command (``rig.command_gain``; 1: none)."""
    direct: bool
    """The controller gives the actuator's input itself (an excitation signal)."""
    samples: int
    """m, sensor samples per control period."""
    substeps: int
    """Physics steps per sample."""
    period: float
    """T_c [s]."""
    rigp: np.ndarray
    """``sensors.rig_vector``: (Δθ, Δα, σ_α, τ_max, V_max, C1, C2)."""
    hpf: np.ndarray
    """(b, a) of the velocity filter, (6,)."""
    obs: np.ndarray
    """(Φ, Γ, L) of the observer, (4, 7)."""
    noise: np.ndarray
    """The gauge noise's standard normal draws, one per reading."""
    disturbed: bool
    """The scenario has a disturbance."""
    disturbance: np.ndarray
    """d(t_k) of eq. 9, (4, n) (a placeholder (4, 1) without)."""
    checked: int
    """How many signals the monitor checks for finiteness."""
    barrier: np.ndarray
    """(first k_b, first v, count) int64 in the signal vector; count 0: no barrier."""
    record: bool
    """Record qpos (and, compiled, the signals)."""


class LoopState(NamedTuple):
    """One sample's state between two updates (what the delay line, filters, plant hold)."""

    x: np.ndarray
    """(4,) the true state at the update."""
    x_m: np.ndarray
    """(4,) the reading the controller gets."""
    obs_x: np.ndarray
    """(4,) the observer's estimate (paper coordinates)."""
    hpf_s: np.ndarray
    """(2, 2) the velocity filter's state per channel."""
    line: np.ndarray
    """(max(d, 1), 2) the delay line, a ring of d slots (next at ``counts[LINE]``): the
    actuator input and the torque it asks for, one slot per sample."""
    io: np.ndarray
    """(4,) the reduced plants' held input, the disturbance's hub force, u_applied, u_asked."""
    d_held: np.ndarray
    """(4,) the reduced plants' held disturbance."""
    fstate: np.ndarray
    """(2,) the friction law's last rate and whether the hub stuck over it."""
    f_pred: np.ndarray
    """(4,) the fractional plant's last predicted right-hand side."""
    counts: np.ndarray
    """int64: readings drawn, f_pred valid, plant steps, failed evaluation, status, steps,
    the delay line's next slot."""


class Record(NamedTuple):
    """What a run records, one column per update (n updates)."""

    x: np.ndarray
    """(4, n) the true state."""
    u: np.ndarray
    """(n,) the torque asked [N·m]."""
    x_measured: np.ndarray
    """(4, n) the reading."""
    control: np.ndarray
    """(n,) the actuator input set [N·m or V]."""
    u_applied: np.ndarray
    """(n,) the torque applied [N·m]."""
    qpos: np.ndarray
    """(nq, n) the joint positions (nq = 0 unrecorded)."""
    sig: np.ndarray
    """(k, n) the controller's signals (k = 0 unrecorded)."""
    x_end: np.ndarray
    """(4,) the state after the last physics step taken."""
    stop_sig: np.ndarray
    """The signals of the update that stopped the run."""


U_HELD, DIST_HUB, U_APPLIED, U_ASKED = range(4)
"""Entries of ``LoopState.io``."""
DRAW, HAVE_PRED, PLANT_STEPS, WHICH, STATUS_CODE, STEPS, LINE = range(7)
"""Entries of ``LoopState.counts``."""


@njit
def _controller(kind: int, t: float, x, y, p, ref, du: float, deriv, sig) -> float:
    """The torque of the controller ``kind`` (its kernel) for one sample."""
    if kind == PROPOSED:
        return proposed.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == DSC:
        return dsc.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == SMC:
        return smc.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == STATE_FEEDBACK:
        return state_feedback.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == PROPOSED_Y:
        return output_proposed.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == DSC_Y:
        return output_dsc.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == SMC_Y:
        return output_smc.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    if kind == RL:
        return rl.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)
    return lqr.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)


@njit
def _to_paper(eta, x) -> None:
    """X = (θ + α, θ̇ + α̇, α, α̇) of η = (θ, α, θ̇, α̇) (eq. 8)."""
    x[0], x[1], x[2], x[3] = eta[0] + eta[1], eta[2] + eta[3], eta[1], eta[3]


@njit
def _measure(rig, st, command: float, start: bool) -> None:
    """The sensors' reading ``st.x_m`` of the true ``st.x`` (:func:`sensors.measure`)."""
    x, out = st.x, np.empty(4)
    eta = np.empty(4)
    eta[0], eta[1], eta[2], eta[3] = x[0] - x[2], x[2], x[1] - x[3], x[3]
    eps = rig.noise[st.counts[DRAW]]
    st.counts[DRAW] += 1
    sensors.measure(
        rig.velocity,
        rig.actuator,
        rig.rigp,
        rig.hpf,
        rig.obs,
        st.obs_x,
        st.hpf_s,
        eps,
        eta,
        command,
        start,
        out,
    )
    _to_paper(out, st.x_m)


@njit
def _input(rig, u: float, theta_dot: float) -> float:
    """The actuator input that asks for the torque u [N·m] at the measured hub rate θ̇_m.

    u itself, except for the ``dc_motor``: V = (u + C2 θ̇_m)/C1 [V], the voltage whose
    torque C1 V − C2 θ̇ is u when θ̇_m is right (MuJoCo clamps it to ``ctrlrange``); u
    itself too when the controller gives the actuator's input (``rig.direct``).
    """
    if rig.actuator == DC_MOTOR and not rig.direct:
        return (u + rig.rigp[6] * theta_dot) / rig.rigp[5]
    return u


@njit
def _delayed(rig, st, value: float, asked: float) -> tuple[float, float]:
    """(input, asked torque) pushed d samples ago; (value, asked) take their slot.

    The line is a ring of d = ``rig.delay`` slots, one push per sample, so an input set at
    sample i acts at sample i + d (0 before the first d samples: the line starts at rest).
    """
    i = st.counts[LINE]
    out_value, out_asked = st.line[i, 0], st.line[i, 1]
    st.line[i, 0], st.line[i, 1] = value, asked
    st.counts[LINE] = (i + 1) % rig.delay
    return out_value, out_asked


@njit
def _advance(c, deriv, work) -> bool:
    """Step the controller's states ``c.y`` by deriv through its memories (``MixedStepper``).

    False when a group's derivative sums to a non-finite value (``CaputoStepper``'s check).
    ``work`` (4, n_states) is scratch: y_n, a group's f, its pushed values, the implicit Δ.
    """
    y = c.y
    y_n, delta = work[0], work[3]
    y_n[:] = y
    for g in range(c.dims.shape[0]):
        m = c.sizes[g]
        f, out = work[1, :m], work[2, :m]
        total = 0.0
        for i in range(m):
            f[i] = deriv[c.idx[g, i]]
            total += f[i]
        if not math.isfinite(total):
            return False
        memory.push(c.dims[g], c.weights[g], c.fold[g], c.state[g], f, f, True, out)
        for i in range(m):
            y[c.idx[g, i]] = out[i]
    if c.implicit:
        for i in range(y.size):
            delta[i] = y[i] - y_n[i]
        if c.code == PROPOSED_Y:
            output_proposed.filter_solve_kernel(delta, c.c0, c.params)
        else:
            proposed.filter_solve_kernel(delta, c.c0, c.params)
        for i in range(y.size):
            y[i] = y_n[i] + delta[i]
    return True


@njit
def plant_x(plant, x) -> None:
    """The plant's true state in paper coordinates into x (4,)."""
    qpos, qvel, ids = plant.qpos, plant.qvel, plant.ids
    if plant.kind == MUJOCO:
        x[0], x[1] = qpos[ids[0]] + qpos[ids[1]], qvel[ids[2]] + qvel[ids[3]]
        x[2], x[3] = qpos[ids[1]], qvel[ids[3]]
    elif plant.kind == BEAM:
        n = plant.arms.size
        phi, rate = np.empty(n), np.empty(n)
        for i in range(n):
            phi[i], rate[i] = qpos[plant.seg[0, i]], qvel[plant.seg[1, i]]
        x3, x4 = tip_in_hub(plant.root, plant.arms, phi, rate)
        x[0], x[1], x[2], x[3] = qpos[ids[0]] + x3, qvel[ids[2]] + x4, x3, x4
    else:
        x[:] = plant.x


@njit
def _forward(plant) -> None:
    """``mj_forward`` of a MuJoCo plant (derived quantities of the current state)."""
    _mj_forward(_address(plant.addr[0]), _address(plant.addr[1]))


@njit
def _set_input(plant, st, value: float) -> None:
    """Hold the actuator input ``value``."""
    if plant.kind == MUJOCO or plant.kind == BEAM:
        plant.ctrl[plant.ids[4]] = value
    else:
        st.io[U_HELD] = value


@njit
def _disturb(plant, st, d) -> None:
    """Hold d = (d1, d2, d3, d4) of eq. 9 (d2, d4 as joint forces M q̈_d on MuJoCo's)."""
    d2, d4 = d[1], d[3]
    if plant.kind == MUJOCO:
        ids, mass = plant.ids, plant.mass
        for i in range(2):
            plant.qfrc[ids[2 + i]] = mass[i, 0] * (d2 - d4) + mass[i, 1] * d4
        st.io[DIST_HUB] = plant.qfrc[ids[2]]
    elif plant.kind == BEAM:  # BeamPlant.set_acceleration_disturbance, M of this state
        acc, force = plant.work[0], plant.work[1]
        acc[plant.ids[2]] = d2 - d4
        for i in range(plant.shape.size):
            acc[plant.seg[1, i]] = d4 * plant.shape[i]
        _forward(plant)
        _mj_mulM(
            _address(plant.addr[0]),
            _address(plant.addr[1]),
            _address(force.ctypes.data),
            _address(acc.ctypes.data),
        )
        plant.qfrc[:] = force
        st.io[DIST_HUB] = force[plant.ids[2]]
    else:
        st.d_held[:] = d


@njit
def _hub_inverse_inertia(plant) -> float:
    """(M⁻¹)_hub,hub: the plant's constant, or solved at this state (the beam)."""
    if plant.fric[2] > 0.0:
        return plant.fric[2]
    unit, column = plant.work[2], plant.work[1]
    unit[:] = 0.0
    unit[plant.ids[2]] = 1.0
    _mj_solveM(
        _address(plant.addr[0]),
        _address(plant.addr[1]),
        _address(column.ctypes.data),
        _address(unit.ctypes.data),
        1,
    )
    return column[plant.ids[2]]


@njit
def _mujoco_steps(plant, st, n: int) -> None:
    """N ``mj_step`` with the hub's friction set before each (``HubFriction.apply``)."""
    fric, fstate, qvel, qfrc, hub = plant.fric, st.fstate, plant.qvel, plant.qfrc, plant.ids[2]
    dry = fric[0] > 0.0 or fric[1] > 0.0
    load = st.io[DIST_HUB] + fric[3]
    for _ in range(n):
        if plant.friction and not dry:
            qfrc[hub] = load
        elif plant.friction:
            rate = qvel[hub]
            if at_rest(rate, fstate[0], fstate[1] != 0.0):
                qvel[hub] = rate = 0.0
                qfrc[hub] = load
                _forward(plant)
                drive = plant.qacc[hub] / _hub_inverse_inertia(plant)
                tau = resting_torque(drive, fric[0], fric[1])
                fstate[1] = 1.0 if holds(drive, fric[0], fric[1]) else 0.0
            else:
                tau = sliding_torque(rate, fric[0])
                fstate[1] = 0.0
            qfrc[hub] = load + tau
            fstate[0] = rate
        _mj_step(_address(plant.addr[0]), _address(plant.addr[1]))


@njit
def _fractional_steps(plant, st, n: int, done: int) -> bool:
    """N PECE steps of the Caputo stepper; False (and where, in ``st.counts``) if not finite.

    ``done``: the plant's steps before these in the run (for the failure's time).
    """
    mat, px, forcing = plant.mat, plant.x, np.empty(4)
    f_n, y_pred, base = np.empty(4), np.empty(4), np.empty(4)
    for i in range(4):
        forcing[i] = mat[1, i] * st.io[U_HELD] + st.d_held[i]
    c0 = mat[0, 4]
    for s in range(n):
        ok, which = linear_rhs(mat[2:6, :4], forcing, px, f_n), 0
        if ok:
            f_end = st.f_pred if st.counts[HAVE_PRED] else f_n
            memory.push(
                plant.mem_dims,
                plant.mem_weights,
                plant.mem_fold,
                plant.mem_state,
                f_n,
                f_end,
                False,
                base,
            )
            for i in range(4):
                y_pred[i] = base[i] + c0 * f_n[i]
            ok, which = linear_rhs(mat[2:6, :4], forcing, y_pred, st.f_pred), 1
        if not ok:
            st.counts[PLANT_STEPS], st.counts[WHICH] = done + s, which
            return False
        for i in range(4):
            px[i] = base[i] + c0 * st.f_pred[i]
        st.counts[HAVE_PRED] = 1
    return True


@njit
def _steps(plant, st, n: int, done: int) -> bool:
    """N physics steps of the plant with the held input; False: the plant is not finite."""
    if plant.kind == MUJOCO or plant.kind == BEAM:
        _mujoco_steps(plant, st, n)
        return True
    if plant.kind == FRACTIONAL:
        return _fractional_steps(plant, st, n, done)
    mat, fric, u = plant.mat, plant.fric, st.io[U_HELD] + plant.fric[3]
    if plant.friction and (fric[0] > 0.0 or fric[1] > 0.0):
        friction_steps(
            mat[10:14, :4],
            mat[2:6, :4],
            mat[6:10, :4],
            mat[1, :4],
            u,
            st.d_held,
            plant.x,
            n,
            fric[0],
            fric[1],
            st.fstate,
        )
    else:
        exact_steps(mat[2:6, :4], mat[6:10, :4], mat[1, :4], u, st.d_held, plant.x, n)
    return True


@njit
def monitor(x, u: float, sig, checked: int, barrier) -> int:
    """:data:`OK`, :data:`DIVERGED` or :data:`BREACHED` of one update.

    A non-finite x (4,), u or one of the first ``checked`` signals, or |x_i| or |u| beyond
    :data:`DIVERGENCE_LIMIT`, is a divergence; k_bi ≤ 0 or |v_i| ≥ k_bi a breach, with
    ``barrier`` = (first k_b, first v, count) in sig.
    """
    finite = math.isfinite(u)
    big = abs(u) > DIVERGENCE_LIMIT
    for i in range(4):
        finite = finite and math.isfinite(x[i])
        big = big or abs(x[i]) > DIVERGENCE_LIMIT
    for i in range(checked):
        finite = finite and math.isfinite(sig[i])
    if not finite or big:
        return DIVERGED
    for i in range(barrier[2]):
        kb, v = sig[barrier[0] + i], sig[barrier[1] + i]
        if kb <= 0 or abs(v) >= kb:
            return BREACHED
    return OK


@njit
def start(plant, rig, st) -> None:
    """The run's first reading ``st.x_m`` of the plant's state (at its reset)."""
    plant_x(plant, st.x)
    st.fstate[0], st.fstate[1] = st.x[1] - st.x[3], 0.0
    if rig.exact:
        st.x_m[:] = st.x
    else:
        _measure(rig, st, 0.0, True)


@njit
def period(plant, rig, st, rec, k: int, u: float, sig) -> int:
    """Update k after the controller's torque u [N·m] and signals sig: the rig's sequence.

    The monitor; the command k u (k = ``rig.command_gain``); its actuator input at the
    measured hub rate, through the delay line (d samples, :func:`_delayed`), set, and
    the torque applied read back (``st.io``); the record of column k; the disturbance
    d(t_k); then each of the m samples: the delayed input set (one push of the line per
    sample), the plant's steps, the sensors' reading. A stopped update (the monitor's
    code) records its column and steps nothing. Returns the status code; ``st.x`` is then
    the state at update k + 1.
    """
    code = monitor(st.x, u, sig, rig.checked, rig.barrier)
    u_go = rig.gain * (0.0 if code == DIVERGED else u)
    rate = st.x_m[1] - st.x_m[3]
    command, u_asked = _input(rig, u_go, rate), u_go
    if rig.delay:
        command, u_asked = _delayed(rig, st, command, u_asked)
    _set_input(plant, st, command)
    u_applied = command
    if rig.actuator != IDEAL and (plant.kind == MUJOCO or plant.kind == BEAM):
        _forward(plant)
        u_applied = plant.sensor[plant.ids[5]]
    rec.x[:, k], rec.u[k], rec.x_measured[:, k] = st.x, u, st.x_m
    rec.control[k], rec.u_applied[k] = command, u_applied
    if rig.record:
        if plant.kind == MUJOCO or plant.kind == BEAM:
            rec.qpos[:, k] = plant.qpos
        else:
            rec.qpos[0, k], rec.qpos[1, k] = st.x[0] - st.x[2], st.x[2]
        if rec.sig.shape[0]:
            rec.sig[:, k] = sig[: rec.sig.shape[0]]
    if code != OK:
        rec.x_end[:] = st.x
        rec.stop_sig[:] = sig[: rec.stop_sig.size]
        return code
    st.io[U_APPLIED], st.io[U_ASKED] = u_applied, u_asked
    if rig.disturbed:
        _disturb(plant, st, rig.disturbance[:, k])
    held = command
    done = st.counts[PLANT_STEPS]
    for j in range(rig.samples):
        if j:  # later samples of the period: this update's input, delayed
            held = _input(rig, u_go, rate)
            if rig.delay:
                held = _delayed(rig, st, held, u_go)[0]
            _set_input(plant, st, held)
        if not _steps(plant, st, rig.substeps, done + j * rig.substeps):
            rec.x_end[:] = plant.x
            return PLANT_NONFINITE
        if not rig.exact:
            plant_x(plant, st.x)
            _measure(rig, st, held, False)
    if rig.exact:
        plant_x(plant, st.x_m)
    st.counts[PLANT_STEPS] = done + rig.samples * rig.substeps
    plant_x(plant, st.x)
    return OK


@njit
def _run(plant, rig, c, st, rec, n: int) -> None:
    """One sample's whole run after :func:`start`; its status and steps into ``st.counts``."""
    deriv, sig, work = np.empty(c.y.size), np.empty(rec.stop_sig.size), np.empty((4, c.y.size))
    u_row = np.empty(1)
    du = 0.0
    for k in range(n):
        u = _controller(
            c.code, rig.period * k, st.x_m, c.y, c.params, c.table[:, k], du, deriv, sig
        )
        u_row[0] = u
        nan_guard(u_row, deriv.reshape((1, deriv.size)))
        u = u_row[0]
        if c.y.size and not _advance(c, deriv, work):
            rec.x_end[:] = st.x
            st.counts[STATUS_CODE], st.counts[STEPS] = CONTROLLER_NONFINITE, k
            return
        code = period(plant, rig, st, rec, k, u, sig)
        if code != OK:
            st.counts[STATUS_CODE], st.counts[STEPS] = code, k if code == DIVERGED else k + 1
            return
        du = st.io[U_APPLIED] - st.io[U_ASKED]
    rec.x_end[:] = st.x
    st.counts[STATUS_CODE], st.counts[STEPS] = OK, n


def rig_arrays(
    rig: RigParams,
    timestep: float,
    control_period: float,
    n: int,
    disturbance: np.ndarray | None,
    model=None,
    direct: bool = False,
    checked: int = 0,
    barrier: tuple[int, int, int] = (0, 0, 0),
    record: bool = True,
) -> RigArrays:
    """The :class:`RigArrays` of a run of n updates on a plant of physics step ``timestep``.

    ``model``: the observer's plant model (the controller's); ``direct``: the controller
    gives the actuator's input; ``checked``, ``barrier``: what the monitor reads of the
    signals (:func:`monitor`).
    """
    ts = rig.sample_period(timestep, control_period)
    samples, substeps = int(round(control_period / ts)), int(round(ts / timestep))
    draws = 1 + n * samples
    noise = (
        np.random.default_rng(rig.seed).standard_normal(draws)
        if rig.gauge_noise > 0
        else np.zeros(draws)
    )
    readings = sensors.Sensors(rig, ts, model)  # the filter's and observer's matrices
    return RigArrays(
        exact=rig.exact_sensors,
        velocity=CODES[rig.velocity],
        actuator=CODES[rig.actuator],
        delay=int(rig.delay),
        gain=float(rig.command_gain),
        direct=direct,
        samples=samples,
        substeps=substeps,
        period=control_period,
        rigp=rig_vector(rig),
        hpf=readings.hpf,
        obs=readings.obs,
        noise=noise,
        disturbed=disturbance is not None,
        disturbance=np.zeros((4, 1)) if disturbance is None else np.ascontiguousarray(disturbance),
        checked=checked,
        barrier=np.array(barrier, dtype=np.int64),
        record=record,
    )


def loop_state(delay: int = 0) -> LoopState:
    """A :class:`LoopState` at rest (zero delay line of ``delay`` slots, filters, counters)."""
    return LoopState(
        x=np.zeros(4),
        x_m=np.zeros(4),
        obs_x=np.zeros(4),
        hpf_s=np.zeros((2, 2)),
        line=np.zeros((max(delay, 1), 2)),
        io=np.zeros(4),
        d_held=np.zeros(4),
        fstate=np.zeros(2),
        f_pred=np.zeros(4),
        counts=np.zeros(7, dtype=np.int64),
    )


def new_record(n: int, nq: int, ns: int, stopped: int) -> Record:
    """An empty :class:`Record` of n updates, nq joint positions and ns signals recorded.

    ``stopped``: how many signals are kept of the update that stops the run.
    """
    return Record(
        x=np.empty((4, n)),
        u=np.empty(n),
        x_measured=np.empty((4, n)),
        control=np.empty(n),
        u_applied=np.empty(n),
        qpos=np.empty((nq, n)),
        sig=np.empty((ns, n)),
        x_end=np.empty(4),
        stop_sig=np.zeros(stopped),
    )


def supported(body, ctrl) -> bool:
    """True when the compiled loop runs this plant and (unstacked) controller whole."""
    if not (isinstance(ctrl, KernelController) and type(ctrl).compiled()):
        return False
    if not callable(getattr(body, "engine_arrays", None)):
        return False
    stepper = getattr(ctrl, "stepper", None)
    groups = getattr(stepper, "groups", [(None, stepper)]) if stepper is not None else []
    return all(int(s.memory.dims[memory.KIND]) != memory.FULL for _, s in groups)


def _barrier(layout) -> tuple[int, int, int]:
    """(first k_b, first v, count) of a kernel's signal layout; count 0 without ``kb``."""
    named = {name: (a, b) for name, a, b in layout}
    if "kb" not in named:
        return (0, 0, 0)
    return (named["kb"][0], named["v"][0], named["kb"][1] - named["kb"][0])


def run_compiled(
    body,
    ctrl,
    x0: np.ndarray,
    n: int,
    control_period: float,
    disturbance: np.ndarray | None,
    rig: RigParams,
    record: bool,
) -> dict:
    """One sample's run by :func:`_run`; what ``run_loop`` records, as a dict of arrays.

    ``body`` is a single plant, ``ctrl`` an unstacked controller (:func:`supported`);
    both are reset here as the Python loop resets them. Returns t, x (4, n), u, x_measured,
    control, u_applied, qpos, internals, x_end, status, code, steps, plant_steps, which.
    """
    body.reset(np.asarray(x0, dtype=float))
    model = ctrl.task.plant if rig.velocity == "observer" else None
    layout = type(ctrl).kernel_signals
    ns = layout[-1][2]
    plant: PlantArrays = body.engine_arrays()
    rigs = rig_arrays(
        rig,
        body.timestep,
        control_period,
        n,
        disturbance,
        model,
        bool(getattr(ctrl, "actuator_input", False)),
        ns,
        _barrier(layout),
        record,
    )
    st = loop_state(rig.delay)
    start(plant, rigs, st)
    ctrl.reset(0.0, st.x_m.copy())
    c: CtrlArrays = ctrl.engine_arrays()
    rec = new_record(n, body.qpos.shape[0] if record else 0, ns if record else 0, ns)
    _run(plant, rigs, c, st, rec, n)
    code, steps, plant_steps = (int(v) for v in st.counts[[STATUS_CODE, STEPS, PLANT_STEPS]])
    body.engine_sync(plant_steps)
    return {
        "x": rec.x,
        "u": rec.u,
        "qpos": rec.qpos,
        "internals": {name: rec.sig[a:b] for name, a, b in layout} if record else {},
        "x_end": rec.x_end,
        "steps": steps,
        "rig": {"x_measured": rec.x_measured, "control": rec.control, "u_applied": rec.u_applied},
        "status": STATUS[code],
        "code": code,
        "plant_steps": plant_steps,
        "which": int(st.counts[WHICH]),
        "stop_signals": {name: rec.stop_sig[a:b] for name, a, b in layout},
    }


class Loop:
    """One sample's rig and plant for a Python controller: :func:`period` per update.

    What ``sim.closed_loop.run_loop`` and the Gymnasium environment step: the controller
    (in Python) gives u from :attr:`x_m`; :meth:`period` runs the rest of the update,
    compiled. The signals the monitor checks are given per update (a plug-in's dict).

    Args:
        body: A plant with ``engine_arrays()``, reset here to x0.
        x0: The initial state (4,), paper coordinates.
        rig: The rig (its ``seed`` the gauge noise's).
        control_period: T_c [s].
        n: Updates of the run (sizes the noise and the record).
        disturbance: d(t_k) (4, n) or None.
        model: The observer's plant model (the controller's), or None.
        direct: The controller gives the actuator's input itself.
        record: Record qpos.
    """

    def __init__(
        self,
        body,
        x0: np.ndarray,
        rig: RigParams,
        control_period: float,
        n: int,
        disturbance: np.ndarray | None = None,
        model=None,
        direct: bool = False,
        record: bool = True,
    ) -> None:
        self.body = body
        body.reset(np.asarray(x0, dtype=float))
        self.plant = body.engine_arrays()
        self.rig = rig_arrays(
            rig, body.timestep, control_period, n, disturbance, model, direct, record=record
        )
        self.state = loop_state(rig.delay)
        self.record = new_record(n, body.qpos.shape[0] if record else 0, 0, 0)
        self._unbarred: dict[int, RigArrays] = {}
        """The rig of :meth:`period` without a barrier, by the count of signals checked."""
        start(self.plant, self.rig, self.state)

    @property
    def x(self) -> np.ndarray:
        """The true state at the update (4,), a copy."""
        return self.state.x.copy()

    @property
    def x_m(self) -> np.ndarray:
        """The reading the controller gets (4,), a copy."""
        return self.state.x_m.copy()

    @property
    def applied(self) -> tuple[float, float]:
        """(u_applied, u_asked) [N·m] of the last update that stepped."""
        return float(self.state.io[U_APPLIED]), float(self.state.io[U_ASKED])

    def period(self, k: int, u: float, sig: np.ndarray, barrier=None) -> int:
        """Update k for the torque u [N·m]: :func:`period`; the status code.

        ``sig`` (k,) the controller's signals (all checked for finiteness); ``barrier``
        (k_b, v) or None.
        """
        checked = sig.size
        if barrier is None:  # the same each update: made once (the kernels only read it)
            rig = self._unbarred.get(checked)
            if rig is None:
                bounds = np.array([0, 0, 0], dtype=np.int64)
                rig = self._unbarred[checked] = self.rig._replace(checked=checked, barrier=bounds)
        else:
            kb, v = (np.asarray(a, dtype=float).ravel() for a in barrier)
            sig = np.concatenate((sig, kb, v))
            bounds = np.array([checked, checked + kb.size, kb.size], dtype=np.int64)
            rig = self.rig._replace(checked=checked, barrier=bounds)
        code = period(self.plant, rig, self.state, self.record, k, float(u), sig)
        if code == OK:
            self.body.engine_sync(self.rig.samples * self.rig.substeps)
        return code
