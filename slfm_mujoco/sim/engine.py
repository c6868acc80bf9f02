"""The compiled engine: a whole closed-loop run of one sample in one compiled call.

:func:`run_compiled` runs what :func:`~slfm_mujoco.sim.closed_loop.run_loop` runs, for one
sample of a built-in controller on the MuJoCo, integer or fractional plant, with the
scenario's rig, as one numba function (:func:`_run`): the controllers' kernels
(``control/*.py``), the Caputo memories (:mod:`slfm_mujoco.fractional.memory`), the sensors
(:mod:`slfm_mujoco.plant.sensors`), the monitor, and the plant's step: MuJoCo's own
``mj_step``/``mj_forward`` called from the compiled code on the plant's ``MjData``, or the
reduced models' exact and PECE steps. Python prepares the arrays (the controller is reset
by its own class) and turns the result into a :class:`~slfm_mujoco.sim.closed_loop.BatchRecord`.
The arithmetic is the same functions the Python loop calls, so both give one result
(``tests/sim/test_engine_fixture.py``, ``tests/sim/test_compiled.py``).

Status codes of :func:`_run`: :data:`OK`, :data:`DIVERGED`, :data:`BREACHED`, and the two
stepper divergences :data:`CONTROLLER_NONFINITE` (the controller's derivative sum overflows)
and :data:`PLANT_NONFINITE` (the fractional plant's right-hand side is not finite).
"""

from __future__ import annotations

import ctypes
import math
import os

import mujoco
import numba
import numpy as np
from llvmlite import binding as llvm
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from slfm_mujoco.control import (
    dsc,
    lqr,
    output_dsc,
    output_lqr,
    output_proposed,
    output_smc,
    proposed,
    smc,
    state_feedback,
)
from slfm_mujoco.fractional import memory
from slfm_mujoco.jit import njit
from slfm_mujoco.plant import sensors
from slfm_mujoco.plant.coordinates import joint_to_paper, paper_to_joint
from slfm_mujoco.plant.friction import at_rest, holds, resting_torque, sliding_torque
from slfm_mujoco.plant.mujoco_plant import MujocoPlant
from slfm_mujoco.plant.reduced_plants import (
    FractionalPlant,
    IntegerPlant,
    exact_steps,
    friction_steps,
    linear_rhs,
)

OK, DIVERGED, BREACHED, CONTROLLER_NONFINITE, PLANT_NONFINITE = range(5)
PROPOSED, DSC, SMC, LQR, STATE_FEEDBACK, PROPOSED_Y, DSC_Y, SMC_Y = range(8)
KERNELS = {
    proposed.ProposedController: PROPOSED,
    dsc.DscController: DSC,
    smc.SmcController: SMC,
    lqr.LqrController: LQR,
    state_feedback.StateFeedbackController: STATE_FEEDBACK,
    output_proposed.OutputProposedController: PROPOSED_Y,
    output_dsc.OutputDscController: DSC_Y,
    output_smc.OutputSmcController: SMC_Y,
    output_lqr.OutputLqrController: LQR,  # the tip LQR's kernel, another K
}
"""The controller classes the compiled loop runs, by kernel code."""
INTEGER, FRACTIONAL, MUJOCO = range(3)
EXACT, HPF, OBSERVER = range(3)
IDEAL, TORQUE, DC_MOTOR = range(3)
DIVERGENCE_LIMIT = 1e6
"""|x_i| [rad, rad/s] or |u| [N·m] above this counts as diverged (long before overflow)."""

_LIBRARY = os.path.join(os.path.dirname(mujoco.__file__), f"libmujoco.so.{mujoco.__version__}")

if numba.config.DISABLE_JIT:  # plain Python: MuJoCo's C functions through ctypes
    _lib = ctypes.CDLL(_LIBRARY)
    _mj_step, _mj_forward = _lib.mj_step, _lib.mj_forward
    for _fn in (_mj_step, _mj_forward):
        _fn.argtypes, _fn.restype = (ctypes.c_void_p, ctypes.c_void_p), None

    def _address(addr):
        """The pointer of an integer address."""
        return ctypes.c_void_p(int(addr))
else:  # compiled: the same functions, linked by name from MuJoCo's library
    llvm.load_library_permanently(_LIBRARY)
    _mj_step = types.ExternalFunction("mj_step", types.void(types.voidptr, types.voidptr))
    _mj_forward = types.ExternalFunction("mj_forward", types.void(types.voidptr, types.voidptr))

    @intrinsic
    def _address(typingctx, addr):
        """The pointer of an integer address (an ``MjModel``'s or ``MjData``'s ``_address``)."""

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], cgutils.voidptr_t)

        return types.voidptr(addr), codegen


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
    return lqr.evaluate_kernel(t, x, y, p, ref, du, deriv, sig)


@njit
def _to_paper(eta, x) -> None:
    """X = (θ + α, θ̇ + α̇, α, α̇) of η = (θ, α, θ̇, α̇) (eq. 8)."""
    x[0], x[1], x[2], x[3] = eta[0] + eta[1], eta[2] + eta[3], eta[1], eta[3]


@njit
def _measure(
    ints, rigp, hpf, obs, obs_x, hpf_s, noise, draw: int, x, command: float, start: bool, x_m
) -> None:
    """The sensors' reading x_m of the true x (paper coordinates), as ``Sensors``."""
    eta = np.empty(4)
    eta[0], eta[1], eta[2], eta[3] = x[0] - x[2], x[2], x[1] - x[3], x[3]
    positions = np.empty(2)
    sensors.read_positions(eta, rigp[0], rigp[1], rigp[2], noise[draw], positions)
    velocity, out = ints[0], np.empty(4)
    out[0], out[1] = positions[0], positions[1]
    if velocity == OBSERVER:
        if start:
            obs_x[0], obs_x[1], obs_x[2], obs_x[3] = (
                positions[0] + positions[1],
                0.0,
                positions[1],
                0.0,
            )
            out[2] = out[3] = 0.0
        else:
            torque = _torque_estimate(ints[1], rigp, command, obs_x[1] - obs_x[3])
            sensors.observer_step(obs[:, :4], obs[:, 4], obs[:, 5:7], obs_x, positions, torque, out)
    elif velocity == HPF:
        if start:
            for ch in range(2):
                hpf_s[ch, 0], hpf_s[ch, 1] = -hpf[0] * positions[ch], hpf[2] * positions[ch]
            out[2] = out[3] = 0.0
        else:
            rates = np.empty(2)
            sensors.highpass_step(hpf[:3], hpf[3:], hpf_s, positions, rates)
            out[2], out[3] = rates[0], rates[1]
    else:
        out[2], out[3] = eta[2], eta[3]
    _to_paper(out, x_m)


@njit
def _torque_estimate(actuator: int, rigp, command: float, theta_dot: float) -> float:
    """``RigParams.torque_estimate``: the torque the software expects from its command."""
    if actuator == TORQUE:
        return min(max(command, -rigp[3]), rigp[3])
    if actuator == DC_MOTOR:
        return rigp[5] * min(max(command, -rigp[4]), rigp[4]) - rigp[6] * theta_dot
    return command


@njit
def _control(actuator: int, rigp, u: float, theta_dot: float) -> float:
    """``RigParams.control``: the actuator input that asks for the torque u."""
    if actuator == DC_MOTOR:
        return (u + rigp[6] * theta_dot) / rigp[5]
    return u


@njit
def _advance(
    gdims, gweights, gfold, gstate, gidx, gcount, c0, implicit: bool, kind: int, p, y, deriv, work
) -> bool:
    """Step the controller's states y by deriv through its memories (``MixedStepper``).

    False when a group's derivative sums to a non-finite value (``CaputoStepper``'s check).
    ``work`` (4, n_states) is scratch: y_n, a group's f, its pushed values, the implicit Δ.
    ``implicit``: the filters of the controller ``kind`` take the linearly implicit step.
    """
    y_n, delta = work[0], work[3]
    y_n[:] = y
    for g in range(gdims.shape[0]):
        m = gcount[g]
        f, out = work[1, :m], work[2, :m]
        total = 0.0
        for i in range(m):
            f[i] = deriv[gidx[g, i]]
            total += f[i]
        if not math.isfinite(total):
            return False
        memory.push(gdims[g], gweights[g], gfold[g], gstate[g], f, f, True, out)
        for i in range(m):
            y[gidx[g, i]] = out[i]
    if implicit:
        for i in range(y.size):
            delta[i] = y[i] - y_n[i]
        if kind == PROPOSED_Y:
            output_proposed.filter_solve_kernel(delta, c0, p)
        else:
            proposed.filter_solve_kernel(delta, c0, p)
        for i in range(y.size):
            y[i] = y_n[i] + delta[i]
    return True


@njit
def _plant_x(kind: int, px, mj_qpos, mj_qvel, mj_ids, x) -> None:
    """The plant's true state in paper coordinates."""
    if kind == MUJOCO:
        q0, q1, d0, d1 = mj_ids[0], mj_ids[1], mj_ids[2], mj_ids[3]
        x[0], x[1] = mj_qpos[q0] + mj_qpos[q1], mj_qvel[d0] + mj_qvel[d1]
        x[2], x[3] = mj_qpos[q1], mj_qvel[d1]
    else:
        x[:] = px


@njit
def _run(
    cfg,
    rigp,
    hpf,
    obs,
    noise,
    disturbance,
    ctrl_p,
    ref_table,
    y,
    gdims,
    gweights,
    gfold,
    gstate,
    gidx,
    gcount,
    c0,
    px,
    pmat,
    pmem_dims,
    pmem_weights,
    pmem_fold,
    pmem_state,
    mj_addr,
    mj_qpos,
    mj_qvel,
    mj_ctrl,
    mj_qfrc,
    mj_sensor,
    mj_ids,
    mass,
    mj_qacc,
    fric,
    rec_x,
    rec_u,
    rec_xm,
    rec_control,
    rec_applied,
    rec_qpos,
    rec_sig,
    out_int,
    x_end,
    stop_sig,
):
    """One sample's whole run; see the module docstring and :func:`run_compiled`.

    cfg = (plant, controller, n, samples, substeps, record, implicit, barrier, exact,
    velocity, actuator, delay, disturbed, signals, direct, friction); rigp = (Δθ, Δα, σ_α,
    τ_max, V_max, C1, C2, T_c); direct: the controller gives the actuator's input itself;
    fric = (F_c, F_s, (M⁻¹)_hub,hub, τ_b) of the hub's dry friction and bias torque
    (``plant/friction.py``; ``friction``: either is there),
    mj_qacc MuJoCo's accelerations for it; out_int = (status, steps, plant steps, which
    evaluation failed) on return; stop_sig the signals of the update that stopped the run.
    """
    plant, kind, n, samples, substeps = cfg[0], cfg[1], cfg[2], cfg[3], cfg[4]
    record, implicit, barrier, exact = cfg[5] != 0, cfg[6] != 0, cfg[7] != 0, cfg[8] != 0
    ints = cfg[9:12]  # velocity, actuator, delay for _measure
    actuator, delay, disturbed = cfg[10], cfg[11], cfg[12] != 0
    period, ns = rigp[7], cfg[13]
    direct, friction = cfg[14] != 0, cfg[15] != 0
    dry = friction and (fric[0] > 0.0 or fric[1] > 0.0)
    dist_hub = 0.0  # the disturbance's share of the hub's qfrc_applied
    x, x_m, plant_steps = np.empty(4), np.empty(4), 0
    deriv, sig, work = np.empty(y.size), np.empty(ns), np.empty((4, y.size))
    obs_x, hpf_s = np.zeros(4), np.zeros((2, 2))
    forcing, f_n, f_pred, y_pred, base = (
        np.zeros(4),
        np.empty(4),
        np.empty(4),
        np.empty(4),
        np.empty(4),
    )
    have_pred = False
    u_held, d_held = 0.0, np.zeros(4)
    line_command, line_asked = 0.0, 0.0  # the delay line's one slot
    draw, du = 0, 0.0
    _plant_x(plant, px, mj_qpos, mj_qvel, mj_ids, x)
    fstate = np.array([x[1] - x[3], 0.0])  # the friction law's last rate, stuck
    if exact:
        x_m[:] = x
    else:
        _measure(ints, rigp, hpf, obs, obs_x, hpf_s, noise, draw, x, 0.0, True, x_m)
        draw += 1
    status, steps = OK, n
    for k in range(n):
        t = period * k
        _plant_x(plant, px, mj_qpos, mj_qvel, mj_ids, x)
        # the controller: its kernel, then its memories (Controller._advance)
        u = _controller(kind, t, x_m, y, ctrl_p, ref_table[:, k], du, deriv, sig)
        du = 0.0
        finite_deriv = True
        for i in range(y.size):
            finite_deriv = finite_deriv and math.isfinite(deriv[i])
        if not finite_deriv:
            deriv[:] = 0.0
            u = np.nan
        if y.size and not _advance(
            gdims, gweights, gfold, gstate, gidx, gcount, c0, implicit, kind, ctrl_p, y, deriv, work
        ):
            status, steps = CONTROLLER_NONFINITE, k
            x_end[:] = x
            break
        # the monitor
        finite = math.isfinite(u)
        big = abs(u) > DIVERGENCE_LIMIT
        for i in range(4):
            finite = finite and math.isfinite(x[i])
            big = big or abs(x[i]) > DIVERGENCE_LIMIT
        for i in range(ns):
            finite = finite and math.isfinite(sig[i])
        diverged = not finite or big
        breached = False
        if barrier and not diverged:
            for i in range(4):
                kb, v = sig[proposed.SIG_KB + i], sig[proposed.SIG_V + i]
                breached = breached or kb <= 0 or abs(v) >= kb
        u_go = 0.0 if diverged else u
        # the actuator input and the delay line, the applied torque
        rate = x_m[1] - x_m[3]
        command = u_go if direct else _control(actuator, rigp, u_go, rate)
        u_asked = u_go
        if delay:
            command, line_command = line_command, command
            u_asked, line_asked = line_asked, u_asked
        if plant == MUJOCO:
            mj_ctrl[mj_ids[4]] = command
            if actuator == IDEAL:
                u_applied = command
            else:
                _mj_forward(_address(mj_addr[0]), _address(mj_addr[1]))
                u_applied = mj_sensor[mj_ids[5]]
        else:
            u_held = command
            u_applied = command
        # the record of update k
        rec_x[:, k], rec_u[k], rec_xm[:, k] = x, u, x_m
        rec_control[k], rec_applied[k] = command, u_applied
        if record:
            if plant == MUJOCO:
                rec_qpos[:, k] = mj_qpos
            else:
                rec_qpos[0, k], rec_qpos[1, k] = x[0] - x[2], x[2]
            rec_sig[:, k] = sig
        if diverged or breached:
            status, steps = (DIVERGED, k) if diverged else (BREACHED, k + 1)
            x_end[:] = x
            stop_sig[:] = sig
            break
        du = u_applied - u_asked
        if disturbed:
            if plant == MUJOCO:
                d2, d4 = disturbance[1, k], disturbance[3, k]
                for i in range(2):
                    mj_qfrc[mj_ids[2 + i]] = mass[i, 0] * (d2 - d4) + mass[i, 1] * d4
                dist_hub = mj_qfrc[mj_ids[2]]
            else:
                d_held[:] = disturbance[:, k]
        # the physics, sample by sample of the rig
        held = command
        for j in range(samples):
            if j:
                held = u_go if direct else _control(actuator, rigp, u_go, rate)
                if delay:
                    held, line_command = line_command, held
                    line_asked = u_go
                if plant == MUJOCO:
                    mj_ctrl[mj_ids[4]] = held
                else:
                    u_held = held
            if plant == MUJOCO:
                for _ in range(substeps):
                    if friction and not dry:
                        mj_qfrc[mj_ids[2]] = dist_hub + fric[3]
                    elif friction:  # HubFriction.apply
                        hub = mj_ids[2]
                        rate_h = mj_qvel[hub]
                        if at_rest(rate_h, fstate[0], fstate[1] != 0.0):
                            mj_qvel[hub] = rate_h = 0.0
                            mj_qfrc[hub] = dist_hub + fric[3]
                            _mj_forward(_address(mj_addr[0]), _address(mj_addr[1]))
                            drive = mj_qacc[hub] / fric[2]
                            tau = resting_torque(drive, fric[0], fric[1])
                            fstate[1] = 1.0 if holds(drive, fric[0], fric[1]) else 0.0
                        else:
                            tau = sliding_torque(rate_h, fric[0])
                            fstate[1] = 0.0
                        mj_qfrc[hub] = dist_hub + fric[3] + tau
                        fstate[0] = rate_h
                    _mj_step(_address(mj_addr[0]), _address(mj_addr[1]))
            elif plant == INTEGER and dry:
                friction_steps(
                    pmat[10:14, :4],
                    pmat[2:6, :4],
                    pmat[6:10, :4],
                    pmat[1, :4],
                    u_held + fric[3],
                    d_held,
                    px,
                    substeps,
                    fric[0],
                    fric[1],
                    fstate,
                )
            elif plant == INTEGER:
                u_in = u_held + fric[3]
                exact_steps(pmat[2:6, :4], pmat[6:10, :4], pmat[1, :4], u_in, d_held, px, substeps)
            else:  # fractional: PECE steps of the Caputo stepper
                for i in range(4):
                    forcing[i] = pmat[1, i] * u_held + d_held[i]
                for s_i in range(substeps):
                    c0p = pmat[0, 4]
                    ok, which = linear_rhs(pmat[2:6, :4], forcing, px, f_n), 0
                    if ok:
                        f_end = f_n if not have_pred else f_pred
                        memory.push(
                            pmem_dims,
                            pmem_weights,
                            pmem_fold,
                            pmem_state,
                            f_n,
                            f_end,
                            False,
                            base,
                        )
                        for i in range(4):
                            y_pred[i] = base[i] + c0p * f_n[i]
                        ok, which = linear_rhs(pmat[2:6, :4], forcing, y_pred, f_pred), 1
                    if not ok:
                        x_end[:] = px
                        out_int[0], out_int[1] = PLANT_NONFINITE, k + 1
                        out_int[2], out_int[3] = plant_steps + j * substeps + s_i, which
                        return
                    for i in range(4):
                        px[i] = base[i] + c0p * f_pred[i]
                    have_pred = True
            if not exact:
                _plant_x(plant, px, mj_qpos, mj_qvel, mj_ids, x)
                _measure(ints, rigp, hpf, obs, obs_x, hpf_s, noise, draw, x, held, False, x_m)
                draw += 1
        if exact:
            _plant_x(plant, px, mj_qpos, mj_qvel, mj_ids, x_m)
        plant_steps += samples * substeps
    if status == OK:
        _plant_x(plant, px, mj_qpos, mj_qvel, mj_ids, x_end)
    out_int[0], out_int[1], out_int[2] = status, steps, plant_steps


def supported(body, ctrl) -> bool:
    """True when the compiled loop runs this plant and (unstacked) controller."""
    if type(ctrl) not in KERNELS or type(body) not in (MujocoPlant, IntegerPlant, FractionalPlant):
        return False
    stepper = getattr(ctrl, "stepper", None)
    return stepper is None or all(
        int(m.dims[memory.KIND]) != memory.FULL for _, m in _groups(stepper)
    )


def _groups(stepper):
    """(state indices, memory) of each order group of a controller's stepper."""
    if hasattr(stepper, "groups"):  # a MixedStepper
        return [(idx, s._mem) for idx, s in stepper.groups]
    return [(np.arange(stepper.n_states), stepper._mem)]


def _pad(arrays: list[np.ndarray], dtype=float) -> np.ndarray:
    """The 2-D arrays stacked on a new first axis, zero-padded to one shape."""
    shape = tuple(max(a.shape[i] for a in arrays) for i in range(2))
    out = np.zeros((len(arrays), *shape), dtype=dtype)
    for g, a in enumerate(arrays):
        out[g, : a.shape[0], : a.shape[1]] = a
    return out


SIGNAL_LAYOUTS = {
    PROPOSED: proposed.SIGNALS,
    DSC: dsc.SIGNALS,
    SMC: smc.SIGNALS,
    LQR: lqr.SIGNALS,
    STATE_FEEDBACK: state_feedback.SIGNALS,
    PROPOSED_Y: proposed.SIGNALS,
    DSC_Y: output_dsc.SIGNALS,
    SMC_Y: output_smc.SIGNALS,
}
"""(name, first, end) of each controller's signals in its kernel's signal vector."""
_CODES = {
    "exact": EXACT,
    "hpf": HPF,
    "observer": OBSERVER,
    "ideal": IDEAL,
    "torque": TORQUE,
    "dc_motor": DC_MOTOR,
}


def run_compiled(
    body,
    ctrl,
    x0: np.ndarray,
    n: int,
    control_period: float,
    disturbance: np.ndarray | None,
    rig,
    record: bool,
) -> dict:
    """One sample's run by :func:`_run`; what ``run_loop`` records, as a dict of arrays.

    ``body`` is a single plant (:func:`supported`), ``ctrl`` an unstacked controller;
    both are reset here as the Python loop resets them. Returns t, x (4, n), u, x_measured,
    control, u_applied, qpos, internals, x_end, status, message, steps.
    """
    ts = rig.sample_period(body.timestep, control_period)
    samples, substeps = int(round(control_period / ts)), int(round(ts / body.timestep))
    body.reset(np.asarray(x0, dtype=float))
    kind = KERNELS[type(ctrl)]
    plant = (
        MUJOCO
        if isinstance(body, MujocoPlant)
        else (INTEGER if isinstance(body, IntegerPlant) else FRACTIONAL)
    )
    exact = rig.exact_sensors
    draws = 1 + n * samples
    noise = (
        np.random.default_rng(rig.seed).standard_normal(draws)
        if rig.gauge_noise > 0
        else np.zeros(draws)
    )
    hpf, obs = np.zeros(6), np.zeros((4, 7))
    if rig.velocity == "hpf":
        b, a = sensors.tustin_highpass(rig.filter_omega, rig.filter_zeta, ts)
        hpf = np.concatenate((b, a))
    elif rig.velocity == "observer":
        o = sensors.Observer(ctrl.task.plant, rig, ts)
        obs = np.hstack((o.phi, o.gamma[:, None], o.gain))
    # the first reading, for the controller's reset (the compiled loop takes it again)
    if exact:
        x_m0 = body.x
    else:
        s0 = sensors.Sensors(rig, ts, ctrl.task.plant if rig.velocity == "observer" else None)
        x_m0 = joint_to_paper(s0.reset(paper_to_joint(body.x)))
    ctrl.reset(0.0, x_m0)
    stepper = getattr(ctrl, "stepper", None)
    if stepper is not None:
        y = stepper.y
        groups = _groups(stepper)
        gdims = np.stack([m.dims.copy() for _, m in groups])
        gweights = _pad([m.weights for _, m in groups])
        gfold = _pad([m.fold for _, m in groups])
        gstate = _pad([m.state for _, m in groups])
        gidx = _pad([idx[None, :] for idx, _ in groups], dtype=np.int64)[:, 0]
        gcount = np.array([idx.size for idx, _ in groups], dtype=np.int64)
        c0 = stepper.c0 if hasattr(stepper, "groups") else np.zeros(y.size)
    else:
        y, gdims = np.zeros(0), np.zeros((0, 6), dtype=np.int64)
        gweights = gfold = gstate = np.zeros((0, 1, 1))
        gidx, gcount, c0 = np.zeros((0, 1), dtype=np.int64), np.zeros(0, np.int64), np.zeros(0)
    barrier = kind in (PROPOSED, PROPOSED_Y)  # the signals of proposed.SIGNAL, both
    implicit = barrier and ctrl.gains.filter_step == "implicit"
    layout = SIGNAL_LAYOUTS[kind]
    ns = layout[-1][2]
    px, pmat = np.zeros(4), np.zeros((14, 5))
    pmem = (np.zeros(6, np.int64), np.zeros((1, 1)), np.zeros((1, 1)), np.zeros((1, 1)))
    mj_addr, mj_ids, mass = np.zeros(2, np.int64), np.zeros(6, np.int64), np.zeros((2, 2))
    dummy = np.zeros(1)
    mj_arrays = (dummy, dummy, dummy, dummy, dummy)
    mj_qacc = dummy
    pp = body.params
    fric = np.array([pp.friction, pp.breakaway, 1.0, pp.hub_bias])
    if plant == MUJOCO:
        m, d = body.model, body.data
        mj_addr = np.array([m._address, d._address], dtype=np.int64)
        mj_arrays = (d.qpos, d.qvel, d.ctrl, d.qfrc_applied, d.sensordata)
        mj_ids = np.array(
            [*body._qpos, *body._dof, body._motor, max(body._torque_sensor, 0)], dtype=np.int64
        )
        mj_qacc = d.qacc
        if pp.has_friction:  # (M⁻¹)_hub,hub of the lumped model (constant: one axis)
            unit, column = np.zeros((1, m.nv)), np.zeros((1, m.nv))
            unit[0, body._dof[0]] = 1.0
            mujoco.mj_solveM(m, d, column, unit)
            fric[2] = column[0, body._dof[0]]
        if disturbance is not None:
            full = np.zeros((m.nv, m.nv))
            mujoco.mj_fullM(m, d, full)
            mass = full[np.ix_(body._dof, body._dof)]
    elif plant == INTEGER:
        px = body.x
        pmat[1, :4], pmat[2:6, :4], pmat[6:10, :4] = body._b, body._phi, body._gamma
        pmat[10:14, :4] = body._a
    else:
        st = body._stepper
        px = st.y
        pmat[0, 4], pmat[1, :4], pmat[2:6, :4] = st._c0, body._b, body._a
        mem = st._mem
        pmem = (mem.dims, mem.weights, mem.fold, mem.state)
    nq = body.qpos.shape[0] if record else 0
    rec = {
        "x": np.empty((4, n)),
        "u": np.empty(n),
        "x_measured": np.empty((4, n)),
        "control": np.empty(n),
        "u_applied": np.empty(n),
        "qpos": np.empty((nq, n)),
        "sig": np.empty((ns if record else 0, n)),
    }
    cfg = np.array(
        [
            plant,
            kind,
            n,
            samples,
            substeps,
            record,
            implicit,
            barrier,
            exact,
            _CODES[rig.velocity],
            _CODES[rig.actuator],
            rig.delay,
            disturbance is not None,
            ns,
            bool(getattr(ctrl, "actuator_input", False)),
            pp.hub_load,
        ],
        dtype=np.int64,
    )
    rigp = np.array(
        [
            rig.encoder_step,
            rig.gauge_resolution,
            rig.gauge_noise,
            rig.torque_limit,
            rig.voltage_limit,
            rig.motor_gain,
            rig.back_emf,
            control_period,
        ]
    )
    out_int, x_end, stop_sig = np.zeros(4, dtype=np.int64), np.empty(4), np.zeros(ns)
    dist = np.zeros((4, 1)) if disturbance is None else np.ascontiguousarray(disturbance)
    _run(
        cfg,
        rigp,
        hpf,
        obs,
        noise,
        dist,
        np.ascontiguousarray(ctrl.params),
        np.ascontiguousarray(ctrl._table),
        y,
        gdims,
        gweights,
        gfold,
        gstate,
        gidx,
        gcount,
        c0,
        px,
        pmat,
        *pmem,
        mj_addr,
        *mj_arrays,
        mj_ids,
        mass,
        mj_qacc,
        fric,
        rec["x"],
        rec["u"],
        rec["x_measured"],
        rec["control"],
        rec["u_applied"],
        rec["qpos"],
        rec["sig"],
        out_int,
        x_end,
        stop_sig,
    )
    status, steps, plant_steps = int(out_int[0]), int(out_int[1]), int(out_int[2])
    _sync_plant(body, plant, px, plant_steps, samples, substeps)
    internals = {name: rec["sig"][a:b] for name, a, b in layout} if record else {}
    return {
        "x": rec["x"],
        "u": rec["u"],
        "qpos": rec["qpos"],
        "internals": internals,
        "x_end": x_end,
        "steps": steps,
        "rig": {k: rec[k] for k in ("x_measured", "control", "u_applied")},
        "status": ("ok", "diverged", "barrier_breach", "diverged", "diverged")[status],
        "code": status,
        "plant_steps": plant_steps,
        "which": int(out_int[3]),
        "stop_signals": {name: stop_sig[a:b] for name, a, b in layout},
    }


def _sync_plant(
    body, plant: int, px: np.ndarray, plant_steps: int, samples: int, substeps: int
) -> None:
    """Leave a reduced plant at the run's end state and time, as its own steps would."""
    if plant == INTEGER:
        body._x = px.copy()
        t = 0.0
        for _ in range(plant_steps // substeps):
            t += substeps * body._dt
        body._t = t
    elif plant == FRACTIONAL:
        body._stepper._y = px.copy()
        body._stepper._n = plant_steps
