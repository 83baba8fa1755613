"""The two studies collected here: monodromy accuracy and vmap scaling of equilibrium branches.

- Monodromy accuracy (jacfwd through the solve vs forward finite differences vs tolerance):
  benchmarks/monodromy_accuracy.py (another issue's script) is imported and its `main()` run,
  which rewrites benchmarks/results/monodromy_accuracy.{json,png}; its rows are quoted here.
  If that script is absent, a compact version below does the same on the same exact cycle.
- vmap scaling: `jax.jit(jax.vmap(...))` of `rj.continue_equilibria_scan` on the subcritical
  Hopf problem, one branch per value of the cubic coefficient `a` (the Hopf point stays at
  mu = 0, the Lyapunov coefficient changes), for batches 1 ... 256: compile time and warm
  time per batch and per branch; benchmarks/results/vmap_scaling.{json,png}.
"""

from __future__ import annotations

import importlib.util
import json
import pathlib
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import railjax as rj
from problems import helpers

BENCH = pathlib.Path(__file__).resolve().parents[1]
RESULTS = BENCH / "results"


# -- monodromy accuracy ----------------------------------------------------------------------


def monodromy_study(run_script=True):
    """Run benchmarks/monodromy_accuracy.py's `main()` with its output redirected to a
    temporary folder (its own results files belong to that script), and keep copies as
    benchmarks/results/compare.monodromy.{json,png}."""
    import shutil
    import tempfile

    path = BENCH / "monodromy_accuracy.py"
    if not path.exists():
        return _compact_monodromy()
    if not run_script:
        js = RESULTS / "monodromy_accuracy.json"
        data = json.loads(js.read_text()) if js.exists() else {"rows": []}
        data["source"] = "benchmarks/results/monodromy_accuracy.json (previous run, reused)"
        data["plot"] = "benchmarks/results/monodromy_accuracy.png"
        return data
    spec = importlib.util.spec_from_file_location("monodromy_accuracy", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    with tempfile.TemporaryDirectory() as tmp:
        mod.RESULTS = pathlib.Path(tmp)
        mod.main()
        data = json.loads((pathlib.Path(tmp) / "monodromy_accuracy.json").read_text())
        png = pathlib.Path(tmp) / "monodromy_accuracy.png"
        if png.exists():
            shutil.copy(png, RESULTS / "compare.monodromy.png")
    (RESULTS / "compare.monodromy.json").write_text(json.dumps(data, indent=1))
    data["source"] = "benchmarks/monodromy_accuracy.py, run now"
    data["plot"] = "benchmarks/results/compare.monodromy.png"
    return data


def _compact_monodromy():
    """Fallback: the exact stable cycle at mu = -0.5, Tsit5, jacfwd vs forward differences."""
    import diffrax as dfx

    mu = -0.5
    c = helpers.subcritical_cycle(mu, "stable")
    r2, period = c["r"] ** 2, c["period"]
    lam = 4 * r2 - 4 * r2 * r2
    e = np.exp(lam * period)
    m_exact = np.array([[1.0, -0.2 * r2 * (e - 1) / lam], [0.0, e]])
    s = jnp.array([0.0, -c["r"]])
    params = helpers.subcritical_params(mu)
    rows = []
    for tol in (1e-6, 1e-8, 1e-10):
        flow = rj.Flow(dfx.Tsit5(), rtol=tol, atol=tol, max_steps=1_000_000)
        phi = jax.jit(lambda y, flow=flow: flow.flow(helpers.hopf_cartesian, y, params, period))
        m_ad = np.asarray(jax.jacfwd(phi)(s))
        base = np.asarray(phi(s))
        m_fd = np.empty((2, 2))
        for j in range(2):
            h = np.sqrt(tol) * (1.0 + abs(float(s[j])))
            m_fd[:, j] = (np.asarray(phi(s.at[j].add(h))) - base) / h
        scale = np.max(np.abs(m_exact))
        rows.append({"solver": "Tsit5", "tol": tol,
                     "jacfwd": float(np.max(np.abs(m_ad - m_exact)) / scale),
                     "finite_diff": float(np.max(np.abs(m_fd - m_exact)) / scale)})
    return {"source": "compact fallback (benchmarks/compare/studies.py)", "rows": rows,
            "plot": "benchmarks/results/compare.monodromy.png"}


# -- vmap scaling ----------------------------------------------------------------------------


def vmap_study(batches=(1, 8, 64, 256), repeats=3, max_steps=40):
    params = helpers.subcritical_params(-0.5)

    def one(a):
        p = dict(params, a=a)
        br = rj.continue_equilibria_scan(helpers.hopf_cartesian, jnp.zeros(2), p,
                                         lambda q: q["mu"], p_span=(-0.5, 0.5), ds=0.07,
                                         ds_max=0.1, max_steps=max_steps)
        sp = br.special
        hopf = jnp.where(sp.valid & (sp.kind == 1), sp.p, jnp.nan)
        return jnp.nanmax(hopf), sp.lyapunov, br.num_points

    fn = jax.jit(jax.vmap(one))
    rows = []
    for b in batches:
        a = jnp.linspace(0.5, 3.0, b)
        t0 = time.perf_counter()
        hopf, _, npts = jax.block_until_ready(fn(a))
        first = time.perf_counter() - t0
        warm = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(a))
            warm.append(time.perf_counter() - t0)
        w = statistics.median(warm)
        err = float(np.nanmax(np.abs(np.asarray(hopf))))
        rows.append({"batch": b, "first_s": first, "warm_s": w, "per_branch_s": w / b,
                     "max_hopf_err": err, "all_found": bool(np.all(np.isfinite(hopf)))})
        print(f"  vmap batch {b:4d}: first {first:7.2f} s, warm {w:8.4f} s, "
              f"{1e3 * w / b:8.3f} ms/branch, max |mu_H| {err:.1e}", flush=True)
    return {"max_steps": max_steps, "rows": rows}


def plot_vmap(data, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    b = np.array([r["batch"] for r in data["rows"]])
    per = np.array([r["per_branch_s"] for r in data["rows"]])
    tot = np.array([r["warm_s"] for r in data["rows"]])
    fig, ax = plt.subplots(figsize=(6, 4.2))
    ax.loglog(b, 1e3 * per, "o-", label="warm time per branch")
    ax.loglog(b, 1e3 * tot, "s--", label="warm time per batch")
    ax.loglog(b, 1e3 * per[0] * np.ones_like(b, dtype=float), "k:", lw=1,
              label="batch 1, per branch")
    ax.set_xlabel("batch size (branches in one jit(vmap(continue_equilibria_scan)))")
    ax.set_ylabel("time, ms")
    ax.set_title("vmap scaling: equilibrium branches with Hopf location (CPU)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_monodromy(data, path):
    """Only for the compact fallback (the full script draws its own figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["rows"]
    fig, ax = plt.subplots(figsize=(6, 4.2))
    tol = np.array([r["tol"] for r in rows])
    ax.loglog(tol, [r["jacfwd"] for r in rows], "o-", label="jacfwd through solve")
    ax.loglog(tol, [r["finite_diff"] for r in rows], "s--", label="forward differences")
    ax.loglog(tol, tol, "k:", lw=1, label="O(TOL)")
    ax.set_xlabel("TOL")
    ax.set_ylabel("relative monodromy error")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
