"""The proposed controller on the N-segment beam, linearized: which modes, which margins.

The beam (``plant.beam.BeamPlant``, MuJoCo) is linearized at rest by central differences of
MuJoCo's forward dynamics, ż = A z + B u with z = (qpos, qvel) of the hub and N hinges, and
its paper coordinates x = C z by differences of ``BeamPlant.x``; the controller by
differences of ``ProposedController.evaluate`` at a zero reference (as
``control.stability``). The closed loop is

    [ż; D^α ξ] = [[A + B K_x C, B K_ξ], [G_x C, G_ξ]] [z; ξ]

and is judged by its eigenvalues (every order 1) or by the argument principle (mixed
orders). Structural damping: hinge damping d_i = β_R k_i (stiffness-proportional), with
β_R = 2ζ/ω_1 so that the first clamped mode has damping ratio ζ.

    python scripts/beam_linear.py --scenario table1-fo --segments 10 --zeta 0.034

With ``--output`` (BEAM.md §11): the zeros of u -> y = theta + lam x3 of the scenario's
[proposed_y] lam for N = 5, 10, 20 (and of the tip x1 beside them), and the closed loop of the
beam with the redefined-output design, its rightmost roots (every order 1) and the count of
unstable roots with the controller's orders, for link damping zeta and 0.01:

    python scripts/beam_linear.py --scenario table1-beam --output
"""

from __future__ import annotations

import argparse
import dataclasses

import mujoco
import numpy as np
import scipy.linalg

from slfm_mujoco.control import controllers
from slfm_mujoco.control.kernel import KernelController
from slfm_mujoco.control.reference import Reference
from slfm_mujoco.control.stability import unstable_roots_mixed
from slfm_mujoco.plant.beam import BeamPlant
from slfm_mujoco.scenario.scenario import load_scenario


def beam_linear(plant: BeamPlant, eps: float = 1e-6):
    """(A, B, C) of the beam at rest: z = (qpos, qvel), x = C z (paper coordinates)."""
    m, d = plant.model, plant.data
    nq, nv = m.nq, m.nv
    n = nq + nv

    def accel(z: np.ndarray, u: float) -> np.ndarray:
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = z[:nq], z[nq:]
        d.ctrl[:] = u
        mujoco.mj_forward(m, d)
        return d.qacc.copy()

    def output(z: np.ndarray) -> np.ndarray:
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.qvel[:] = z[:nq], z[nq:]
        return plant.x

    a = np.zeros((n, n))
    a[:nq, nq:] = np.eye(nv)
    c = np.zeros((4, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = eps
        a[nq:, j] = (accel(e, 0.0) - accel(-e, 0.0)) / (2 * eps)
        c[:, j] = (output(e) - output(-e)) / (2 * eps)
    b = np.zeros(n)
    b[nq:] = (accel(np.zeros(n), eps) - accel(np.zeros(n), -eps)) / (2 * eps)
    return a, b, c


def transmission_zeros(a: np.ndarray, b: np.ndarray, c_row: np.ndarray) -> np.ndarray:
    """Finite zeros of c_row (sI − A)⁻¹ b: generalized eigenvalues of [[A, b], [c, 0]]."""
    n = a.shape[0]
    m = np.block([[a, b[:, None]], [c_row[None, :], np.zeros((1, 1))]])
    e = np.zeros_like(m)
    e[:n, :n] = np.eye(n)
    z = scipy.linalg.eigvals(m, e)
    return np.sort_complex(z[np.isfinite(z)])


def controller_linear(ctrl: KernelController, eps: float = 1e-7):
    """(K_x, K_ξ, G_x, G_ξ): u and D^α ξ differentiated at x = 0, ξ = 0."""
    ctrl.reset(0.0, np.zeros(4))
    ns = ctrl.n_states
    base = np.zeros(ns)

    def f(x, xi):
        u, deriv, _ = ctrl.evaluate(0.0, x, xi)
        return u, deriv

    kx, gx = np.zeros(4), np.zeros((ns, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = eps
        (up, dp), (um, dm) = f(e, base), f(-e, base)
        kx[j], gx[:, j] = (up - um) / (2 * eps), (dp - dm) / (2 * eps)
    kxi, gxi = np.zeros(ns), np.zeros((ns, ns))
    for j in range(ns):
        e = np.zeros(ns)
        e[j] = eps
        (up, dp), (um, dm) = f(np.zeros(4), e), f(np.zeros(4), -e)
        kxi[j], gxi[:, j] = (up - um) / (2 * eps), (dp - dm) / (2 * eps)
    return kx, kxi, gx, gxi


def damped_beam(scenario, segments: int, zeta: float) -> BeamPlant:
    """The beam with stiffness-proportional hinge damping of ratio zeta on clamped mode 1."""
    plant = BeamPlant(scenario.plant, segments=segments)
    if zeta > 0:
        k = plant.model.jnt_stiffness[1:].copy()
        plant.model.dof_damping[1:] = 2 * zeta / plant.beam.clamped_frequency(1) * k
    return plant


def build_controller(scenario, name: str = "proposed", overrides=None):
    """Controller ``name`` of the scenario's gains at a zero reference (for the linearization)."""
    task = dataclasses.replace(scenario.task("mujoco"), reference=Reference((0.0,), (1.0,)))
    table = scenario.controllers.get(name, {})
    return controllers()[name](task, table, **(overrides or {}))


def loop_jacobian(beam, ctrl):
    """(J, orders) of the beam (A, B, C) closed by the controller ``ctrl`` (module docstring)."""
    a, b, c = beam
    kx, kxi, gx, gxi = controller_linear(ctrl)
    n, ns = a.shape[0], kxi.size
    jac = np.zeros((n + ns, n + ns))
    jac[:n, :n] = a + np.outer(b, kx @ c)
    jac[:n, n:] = np.outer(b, kxi)
    jac[n:, :n] = gx @ c
    jac[n:, n:] = gxi
    return jac, np.concatenate((np.ones(n), ctrl.state_orders()))


def closed_loop(scenario, segments: int, zeta: float, overrides=None, name: str = "proposed"):
    """(J, orders, A) of beam + controller ``name`` (its scenario gains, then overrides)."""
    beam = beam_linear(damped_beam(scenario, segments, zeta))
    jac, orders = loop_jacobian(beam, build_controller(scenario, name, overrides))
    return jac, orders, beam[0]


def report(scenario_name: str, segments: int, zeta: float, sets: dict[str, dict]) -> None:
    s = load_scenario(scenario_name)
    for label, ov in sets.items():
        jac, orders, a = closed_loop(s, segments, zeta, ov)
        open_modes = np.sort(np.abs(np.linalg.eigvals(a).imag))[::2]
        open_modes = open_modes[open_modes > 1e-6]
        eig = np.linalg.eigvals(jac)
        worst = eig[np.argsort(-eig.real)[:6]]
        mixed = unstable_roots_mixed(jac, orders) if np.any(orders != 1.0) else None
        print(
            f"{scenario_name} {label} N={segments} zeta={zeta}: beam modes "
            f"{np.round(open_modes[:4], 1).tolist()} rad/s; closed loop (orders 1) "
            f"max Re = {eig.real.max():+.3g}, rightmost "
            f"{[f'{z.real:+.3g}{z.imag:+.4g}j' for z in worst[::2]]}; unstable roots with "
            f"the controller's orders: {mixed}",
            flush=True,
        )


def output_report(scenario_name: str, zeta: float) -> bool:
    """Zeros of u -> y and closed-loop roots for N = 5, 10, 20; True if all in Re s < 0."""
    s = load_scenario(scenario_name)
    lam = s.controllers["proposed_y"]["lam"]
    ok = True
    for n in (5, 10, 20):
        for z_beam in (zeta, 0.01):
            a, b, c = beam_linear(damped_beam(s, n, z_beam))
            y_row = c[0] - (1 - lam) * c[2]
            zeros = transmission_zeros(a, b, y_row)
            tip = transmission_zeros(a, b, c[0])
            jac, orders, _ = closed_loop(s, n, z_beam, name="proposed_y")
            eig = np.linalg.eigvals(jac)
            # the contour's half circle must enclose every root: the damped beam's overdamped
            # top modes reach |s| ~ 1e6 1/s at N = 20
            mixed = unstable_roots_mixed(
                jac, orders, w_max=max(1e6, 10 * np.abs(eig).max()), n_points=40001
            )
            rhp_tip = np.sort(tip[tip.real > 1e-6].real)
            slow = np.sort_complex(zeros[np.argsort(np.abs(zeros))[:4]])
            ok &= bool(zeros.real.max() < 0 and eig.real.max() < 0 and mixed == 0)
            print(
                f"N={n} zeta={z_beam}: zeros of u -> y (lam={lam}): max Re = "
                f"{zeros.real.max():+.3g}, slowest "
                f"{[f'{z.real:+.3g}{z.imag:+.4g}j' for z in slow]}; tip x1: zeros in Re s > 0 "
                f"from {rhp_tip[0]:.3g}; closed loop (orders 1): max Re = "
                f"{eig.real.max():+.3g}; unstable roots with the controller's orders: "
                f"{mixed}",
                flush=True,
            )
    print(
        "every zero and closed-loop root in the left half-plane"
        if ok
        else "NOT every zero and root is in the left half-plane"
    )
    return ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="table1-fo")
    ap.add_argument("--segments", type=int, default=10)
    ap.add_argument("--zeta", type=float, default=0.034)
    ap.add_argument(
        "--output",
        action="store_true",
        help="the redefined output of the scenario's [proposed_y] (BEAM.md §11)",
    )
    args = ap.parse_args()
    if args.output:
        raise SystemExit(0 if output_report(args.scenario, args.zeta) else 1)
    sets = {
        "file gains": {},
        "c=(15,30,30,30) beta=(40,150,150)": {
            "c": (15.0, 30.0, 30.0, 30.0),
            "beta": (40.0, 150.0, 150.0),
        },
        "c=(15,20,20,20) beta=(40,60,60)": {
            "c": (15.0, 20.0, 20.0, 20.0),
            "beta": (40.0, 60.0, 60.0),
        },
        "c=(5,20,20,20) beta=(20,60,60)": {
            "c": (5.0, 20.0, 20.0, 20.0),
            "beta": (20.0, 60.0, 60.0),
        },
    }
    s = load_scenario(args.scenario)
    a, b, c = beam_linear(BeamPlant(s.plant, segments=args.segments))
    z = transmission_zeros(a, b, c[0])
    print(
        f"u -> tip angle x1 of the {args.segments}-segment beam: zeros in Re s > 0 "
        f"{np.round(np.sort(z[z.real > 1e-6].real)[:4], 1).tolist()} rad/s (the lumped "
        f"model has none)",
        flush=True,
    )
    for zeta in (0.0, args.zeta):
        report(args.scenario, args.segments, zeta, sets)


if __name__ == "__main__":
    main()
