"""Benchmark of the Caputo stepper: fast (SOE) vs full memory vs pycaputo, one process.

Problem: 40 decoupled relaxations D^q y_i = -λ_i y_i, y_i(0) = 1, λ_i = 1 .. 10, exact
y_i = E_q(-λ_i t^q); step dt = 1e-3 [s], N = 2e3, 2e4, 2e5 steps (t_end = N dt). Errors are
the max over states and over 10 check times in [t_end/10, t_end] against Mittag-Leffler.
BLAS is pinned to one thread so that the timings do not depend on the machine's load.

Usage: python scripts/bench_caputo.py [--q 0.9] [--states 40] [--no-pycaputo]
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from slfm_mujoco.fractional.caputo import CaputoStepper  # noqa: E402
from slfm_mujoco.fractional.exact import relaxation  # noqa: E402

DT = 1e-3


def exact_at(steps, q, lam):
    t = steps * DT
    return np.array([[relaxation(tt, q, lm) for tt in t] for lm in lam])  # (states, checks)


def run_ours(method, q, lam, n, mode):
    fun = (lambda t, y: -lam * y) if mode == "step" else None
    st = CaputoStepper(fun, 0.0, np.ones(lam.size), q, DT, method=method, t_end=n * DT)
    checks = np.linspace(n // 10, n, 10).astype(int)
    check_set = set(checks.tolist())
    out = []
    t0 = time.perf_counter()
    if mode == "step":
        for k in range(1, n + 1):
            y = st.step()
            if k in check_set:
                out.append(y)
    else:
        y = st.y
        for k in range(1, n + 1):
            y = st.advance(-lam * y)
            if k in check_set:
                out.append(y)
    el = time.perf_counter() - t0
    return el / n, np.array(out).T, checks, st.n_modes


def run_pycaputo(q, lam, n):
    from pycaputo.controller import make_fixed_controller
    from pycaputo.derivatives import CaputoDerivative
    from pycaputo.events import StepCompleted
    from pycaputo.fode import caputo
    from pycaputo.stepping import evolve

    m = caputo.PECE(
        ds=tuple(CaputoDerivative(alpha=q) for _ in lam),
        control=make_fixed_controller(DT, tstart=0.0, tfinal=n * DT),
        source=lambda t, y: -lam * y,
        y0=(np.ones(lam.size),),
        corrector_iterations=1,
    )
    checks = set(np.linspace(n // 10, n, 10).astype(int).tolist())
    out = []
    t0 = time.perf_counter()
    for ev in evolve(m, dtinit=DT):
        if isinstance(ev, StepCompleted) and ev.iteration in checks:
            out.append(ev.y)
    el = time.perf_counter() - t0
    return el / n, np.array(out).T


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--q", type=float, default=0.9)
    ap.add_argument("--states", type=int, default=40)
    ap.add_argument("--no-pycaputo", action="store_true")
    ap.add_argument("--pycaputo-max", type=int, default=20000)
    ap.add_argument("--full-max", type=int, default=20000)
    args = ap.parse_args()
    q = args.q
    lam = np.linspace(1.0, 10.0, args.states)
    print(
        f"q = {q}, {lam.size} states, dt = {DT:g} s, BLAS threads = "
        f"{os.environ['OPENBLAS_NUM_THREADS']}"
    )
    print(f"{'N':>7} {'solver':<22} {'us/step':>10} {'max err':>10} {'modes':>6}")
    per_step = {}
    for n in (2000, 20000, 200000):
        for method, mode in (
            ("fast", "step"),
            ("full", "step"),
            ("fast", "advance"),
            ("full", "advance"),
        ):
            if method == "full" and n > args.full_max:
                continue
            c, y, checks, nm = run_ours(method, q, lam, n, mode)
            if mode == "step" and method == "fast":
                ex = exact_at(checks, q, lam)
            err = np.abs(y - ex).max()
            per_step[(n, method, mode)] = (c, err)
            print(f"{n:>7} {method + ' ' + mode:<22} {c * 1e6:>10.2f} {err:>10.2e} {nm:>6}")
        if not args.no_pycaputo and n <= args.pycaputo_max:
            c, y = run_pycaputo(q, lam, n)
            err = np.abs(y - ex).max()
            per_step[(n, "pycaputo", "step")] = (c, err)
            print(f"{n:>7} {'pycaputo PECE':<22} {c * 1e6:>10.2f} {err:>10.2e} {'-':>6}")
    print("\nratios (per-step cost)")
    for mode in ("step", "advance"):
        f = {n: per_step[(n, "fast", mode)][0] for n in (2000, 20000, 200000)}
        print(f"  fast {mode}: cost(2e5)/cost(2e3) = {f[200000] / f[2000]:.2f}  (target <= 1.5)")
        for n in (2000, 20000):
            if (n, "full", mode) in per_step:
                r = per_step[(n, "full", mode)][0] / f[n]
                print(f"  full/fast {mode} at N = {n}: {r:.1f}x  (target >= 20 at 2e4)")
    for n in (2000, 20000):
        if (n, "pycaputo", "step") in per_step:
            pc, pe = per_step[(n, "pycaputo", "step")]
            fc, fe = per_step[(n, "fast", "step")]
            print(
                f"  pycaputo/fast step at N = {n}: {pc / fc:.1f}x  (target >= 50 at 2e4); "
                f"errors {fe:.2e} (fast) vs {pe:.2e} (pycaputo)"
            )


if __name__ == "__main__":
    main()
