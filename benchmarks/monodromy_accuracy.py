"""Monodromy accuracy versus integration tolerance: jacfwd through the solve vs finite differences.

The seed (section "Direct computation of limit cycle solutions") claims that integrating the
variational equations (5) with the nominal system gives the shooting Jacobian with error
O(TOL), where column-wise finite differences give O(sqrt(TOL)). Here `jax.jacfwd` through the
diffrax solve (ForwardMode adjoint) plays the role of the variational equations, and for the
explicit solver the variational equations themselves are integrated too
(`rj.periodic.variational_flow`, with the field's Jacobian from coloured linearisations: the
path `continue_cycles` takes above 20 states), column "variational", and on the adaptive
flow's own step grid with the sensitivity by RK4 (`scheme="rk4"`, the default of that path
on a frozen grid from v25: `O(h^4)` in the flow's steps, about `TOL^(4/5)` for Tsit5),
column "variational_rk4".

Problem: the stable cycle of r' = r (mu + 2 r^2 - r^4), theta' = 1 + 0.1 r^2 at mu = -0.5, in
Cartesian form. At s = (0, -r) (x = 0 crossed upwards) the exact monodromy is

    M = [[1, -0.2 r^2 (e^{lam T} - 1) / lam], [0, e^{lam T}]],  lam = 4 r^2 - 4 r^4,

from the radial variational equation d(dr)/dt = lam dr and d(dtheta)/dt = 0.2 r dr.

Run: `python benchmarks/monodromy_accuracy.py` (writes benchmarks/results/monodromy_accuracy.png
and .json). About a minute on a 2-core CPU.
"""

import json
import os
import pathlib
import platform
import time

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import diffrax as dfx  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

jax.config.update("jax_enable_x64", True)

import railjax as rj  # noqa: E402

RESULTS = pathlib.Path(__file__).parent / "results"
TOLS = [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11]
MU = -0.5


def field(t, y, params):
    x, v = y[0], y[1]
    r2 = x * x + v * v
    g = params["mu"] + 2.0 * r2 - r2 * r2
    w = 1.0 + 0.1 * r2
    return jnp.stack([g * x - w * v, g * v + w * x])


def exact_cycle(mu):
    r2 = 1.0 + np.sqrt(1.0 + mu)
    period = 2 * np.pi / (1 + 0.1 * r2)
    lam = 4 * r2 - 4 * r2 * r2
    e = np.exp(lam * period)
    m = np.array([[1.0, -0.2 * r2 * (e - 1) / lam], [0.0, e]])
    return np.array([0.0, -np.sqrt(r2)]), period, m


def errors(solver_name, solver, tol, s, period, m_exact, params):
    # rtol = atol = TOL, the usual single "TOL" of the seed's DASSL-type codes.
    flow = rj.Flow(solver, rtol=tol, atol=tol, max_steps=1_000_000)

    @jax.jit
    def phi(y):
        return flow.flow(field, y, params, period)

    m_ad = np.asarray(jax.jit(jax.jacfwd(phi))(s))
    # Forward differences with the textbook step h = sqrt(TOL) (1 + |s_j|): balances the
    # O(h) truncation error against the O(TOL / h) integration noise.
    base = np.asarray(phi(s))
    m_fd = np.empty((2, 2))
    for j in range(2):
        h = np.sqrt(tol) * (1.0 + abs(float(s[j])))
        m_fd[:, j] = (np.asarray(phi(s.at[j].add(h))) - base) / h
    scale = np.max(np.abs(m_exact))
    row = {
        "solver": solver_name,
        "tol": tol,
        "jacfwd": float(np.max(np.abs(m_ad - m_exact)) / scale),
        "finite_diff": float(np.max(np.abs(m_fd - m_exact)) / scale),
        "variational": None,
        "variational_rk4": None,
    }
    if isinstance(solver, dfx.AbstractERK):  # the variational path needs an explicit method
        sp = rj.periodic.JacobianSparsity(np.ones((2, 2), dtype=bool))
        _, m_var, _ = jax.jit(lambda y: rj.periodic.variational_flow(
            flow, field, y, params, lambda q: q["mu"], period, sp))(s)
        row["variational"] = float(np.max(np.abs(np.asarray(m_var) - m_exact)) / scale)
        grid = flow.step_grid(field, s, params, period)
        _, m_rk4, _ = jax.jit(lambda y, g: rj.periodic.variational_flow(
            flow, field, y, params, lambda q: q["mu"], period, sp, grid=g, scheme="rk4"))(
            s, grid)
        row["variational_rk4"] = float(np.max(np.abs(np.asarray(m_rk4) - m_exact)) / scale)
    return row


def main():
    s_np, period, m_exact = exact_cycle(MU)
    s = jnp.asarray(s_np)
    params = {"mu": jnp.asarray(MU)}
    solvers = {"Tsit5": dfx.Tsit5(), "Kvaerno5+StageChord": rj.periodic.implicit_solver()}
    rows = []
    t0 = time.perf_counter()
    for name, solver in solvers.items():
        for tol in TOLS:
            row = errors(name, solver, tol, s, period, m_exact, params)
            rows.append(row)
            var = "" if row["variational"] is None else (
                f"  variational {row['variational']:9.2e}  rk4 {row['variational_rk4']:9.2e}")
            print(f"{name:22s} TOL={tol:7.0e}  jacfwd {row['jacfwd']:9.2e}  "
                  f"finite differences {row['finite_diff']:9.2e}{var}")
    print(f"total {time.perf_counter() - t0:.1f} s")

    RESULTS.mkdir(exist_ok=True)
    meta = {"device": jax.devices()[0].device_kind, "cpu": platform.processor(),
            "dtype": "float64", "mu": MU, "period": period, "rows": rows}
    (RESULTS / "monodromy_accuracy.json").write_text(json.dumps(meta, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4.5))
    tol = np.array(TOLS)
    for (name, marker) in zip(solvers, "os"):
        sub = [r for r in rows if r["solver"] == name]
        ax.loglog([r["tol"] for r in sub], [r["jacfwd"] for r in sub], marker + "-",
                  label=f"jacfwd through solve ({name})")
        ax.loglog([r["tol"] for r in sub], [r["finite_diff"] for r in sub], marker + "--",
                  label=f"forward differences ({name})")
        if sub[0]["variational"] is not None:
            ax.loglog([r["tol"] for r in sub], [r["variational"] for r in sub], marker + ":",
                      label=f"variational equations ({name})")
            ax.loglog([r["tol"] for r in sub], [r["variational_rk4"] for r in sub],
                      marker + "-.", label=f"variational, RK4 on its grid ({name})")
    ax.loglog(tol, tol, "k:", lw=1, label="O(TOL)")
    ax.loglog(tol, np.sqrt(tol), "k-.", lw=1, label="O(sqrt TOL)")
    ax.set_xlabel("integration tolerance TOL (rtol = atol)")
    ax.set_ylabel("max |M - M_exact| / max |M_exact|")
    ax.set_title("Monodromy error, subcritical cycle mu = -0.5")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(RESULTS / "monodromy_accuracy.png", dpi=120)
    print(f"wrote {RESULTS / 'monodromy_accuracy.png'}")


if __name__ == "__main__":
    main()
