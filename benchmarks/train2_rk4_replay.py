"""Replay the step at which train-2's rk4x2 run stalls (its fold at 94.46 m/s).

`critical_speeds(train-2, variational_scheme="rk4x2")` runs until three steps in a row
have failed below ds 1e-4 (about 100 s warm with a kernel store). At the last accepted
point and the failing step's ds, the coarse level's residual and Jacobian (the strided
grid, every 2.5th step of the frozen one) are evaluated with "rk4x2" and with "stages"
and compared: their difference, the bordered matrix's conditioning, the leading moduli of
each monodromy; then the step itself with each scheme.

    python benchmarks/train2_rk4_replay.py [KERNEL_STORE]   # -> stdout
"""

import dataclasses
import os
import sys
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import equinox as eqx  # noqa: E402
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.continuation._driver import _step  # noqa: E402
from railjax.periodic import _cycle_branch  # noqa: E402


def main():
    if len(sys.argv) > 1:
        rj.use_kernel_store(sys.argv[1])
    cap = {}
    run = _cycle_branch.run_continuation

    def spy(problem, alg, *a, **kw):
        cap.update(problem=problem, alg=alg, p_span=kw.get("p_span"))
        return run(problem, alg, *a, **kw)

    _cycle_branch.run_continuation = spy
    states = []

    def callback(state):
        states.append(state)
        if bool(state.accepted):
            cap["last_ok"] = state
        return int(state.num_fail) >= 3 and float(state.ds) < 1e-4

    t0 = time.time()
    rj.critical_speeds(rj.vehicles.load("train-2"), v_range=(20.0, 160.0),
                       variational_scheme="rk4x2", callback=callback)
    problem, alg, st = cap["problem"], cap["alg"], cap["last_ok"]
    ds = states[-1].ds
    print("run", round(time.time() - t0, 1), "s,", len(states), "steps, last accepted p",
          float(st.p), "ds", float(ds), flush=True)
    m = st.u.shape[0]
    n = m - 1
    z_pred = jnp.concatenate([st.u, st.p[None]]) + ds * st.tau
    coarse = problem.freeze(z_pred[:m], z_pred[m], False).coarse()
    out = {}
    for name, prob in [("rk4x2", coarse),
                       ("stages", dataclasses.replace(coarse, variational_scheme="stages"))]:
        r, jac = jax.jit(prob.residual_and_jacobian)(z_pred[:m], z_pred[m])
        out[name] = (np.asarray(r), np.asarray(jac))
    (r4, j4), (rs, js) = out["rk4x2"], out["stages"]
    print("coarse residual: max", np.max(np.abs(rs)), "difference", np.max(np.abs(r4 - rs)))
    print("Jacobians' relative difference", np.linalg.norm(j4 - js) / np.linalg.norm(js))
    w = np.asarray(alg.weights(m, jnp.float64))
    for name, (_, jac) in out.items():
        sv = np.linalg.svd(np.vstack([jac, (w * np.asarray(st.tau))[None]]),
                           compute_uv=False)
        mu = np.sort(np.abs(np.linalg.eigvals(jac[:n, :n] + np.eye(n))))[::-1]
        print(name, "bordered cond", sv[0] / sv[-1], "leading |mu|", mu[:6])
    for name, prob in [("rk4x2", problem),
                       ("stages", dataclasses.replace(problem, variational_scheme="stages"))]:
        new = _step(prob, alg, eqx.tree_at(lambda s: s.ds, st, ds), cap["p_span"], 400)
        print(name, "step accepted", bool(new.accepted), "Jacobians", int(new.num_newton),
              "residuals", int(new.num_residual), flush=True)


if __name__ == "__main__":
    main()
