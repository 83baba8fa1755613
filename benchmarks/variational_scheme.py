"""The two ways of integrating a variational Jacobian on a step grid: cost and accuracy.

At the hunting motion of `step_anatomy.FlangeCase` (coach-3d: every wheelset shifted 4 mm,
simulated 3 s; in flange contact at 150 m/s, clear of it at 70 m/s; a period of about
0.17 s), on the shooting flow's frozen grid (Tsit5 at the default rtol 1e-10) and on its
every 2.5th step (the corrector's coarse Jacobian, `jacobian_stride`):

- `stages`: the Jacobian flow's Tsit5 at every stage (the exact derivative of the
  discrete flow map; railjax before v25);
- `rk4`: Tsit5 for `y`, the classical RK4 for `Phi` with the field's Jacobian at the step
  ends and the dense output's midpoint (`variational_flow(scheme="rk4")`, the
  `variational_scheme="rk4"` option of v25);
- `rk4x2`: the same with every step cut in two RK4 steps (four linearisations a step).

For each: the median time of `--repeats` warm calls (variants alternated), the relative
error of the monodromy entries and of the parameter column against the "stages"
Jacobian on the adaptive grid of an rtol-1e-12 flow, and of the four leading Floquet
moduli.

    python benchmarks/variational_scheme.py [--model coach-3d] [--speeds 70 150]
        [--rk4-strides 1.6 2.0]   # rk4 also on every 1.6th / 2nd step

-> `results/variational_scheme_<model>.json`.
"""

import argparse
import json
import os
import pathlib
import statistics
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from step_anatomy import FlangeCase  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.periodic._sensitivity import variational_flow  # noqa: E402
from railjax.periodic._shooting import coarser_grid  # noqa: E402

HERE = pathlib.Path(__file__).parent


def leading(m, k=4):
    return np.sort(np.abs(np.linalg.eigvals(np.asarray(m))))[::-1][:k]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="coach-3d")
    ap.add_argument("--speeds", type=float, nargs="+", default=[70.0, 150.0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--rk4-strides", type=float, nargs="*", default=[1.6, 2.0],
                    help="more strides of the fine grid for the rk4 scheme")
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows = []
    for speed in args.speeds:
        case = FlangeCase(args.model, speed)
        pr, u, p = case.problem, case.u, case.p
        par = pr.params_at(p)
        s, period = u[:-1], u[-1]
        grid = jax.jit(lambda u, p: pr.freeze(u, p).grid)(u, p)
        grids = {"fine": grid, "strided": coarser_grid(grid, case.stride)}
        grids.update({f"every{r:g}": coarser_grid(grid, r) for r in args.rk4_strides})
        ref_flow = rj.Flow(dfx.Tsit5(), rtol=1e-12, atol=1e-14)
        ref_grid = jax.jit(lambda s, par, t: ref_flow.step_grid(case.f, s, par, t))(
            s, par, period)
        ref = jax.jit(lambda s, par, t, g: variational_flow(
            ref_flow, case.f, s, par, pr.where, t, case.sparsity, grid=g))(
            s, par, period, ref_grid)
        y_ref, m_ref, dp_ref = (np.asarray(x) for x in ref)
        mu_ref = leading(m_ref)
        fns = {scheme: jax.jit(lambda s, par, t, g, scheme=scheme: variational_flow(
            case.jflow, case.f, s, par, pr.where, t, case.sparsity, grid=g, scheme=scheme))
            for scheme in ("stages", "rk4", "rk4x2")}
        times = {(sc, gn): [] for sc in fns for gn in grids
                 if sc == "rk4" or not gn.startswith("every")}
        outs = {}
        for (sc, gn) in times:
            outs[sc, gn] = jax.block_until_ready(fns[sc](s, par, period, grids[gn]))
        for _ in range(args.repeats):
            for (sc, gn) in times:
                t0 = time.perf_counter()
                jax.block_until_ready(fns[sc](s, par, period, grids[gn]))
                times[sc, gn].append(time.perf_counter() - t0)
        row = {"speed": speed, "fine_steps": int(jnp.sum(grid < 1.0)),
               "strided_steps": int(jnp.sum(grids["strided"] < 1.0)),
               **{f"{gn}_steps": int(jnp.sum(g < 1.0)) for gn, g in grids.items()
                  if gn.startswith("every")},
               "stride": case.stride, "reference_steps": int(jnp.sum(ref_grid < 1.0)),
               "leading_moduli_reference": mu_ref.tolist()}
        for (sc, gn), out in outs.items():
            y, m, dp = (np.asarray(x) for x in out)
            row[f"{sc}_{gn}"] = {
                "time_s": float(statistics.median(times[sc, gn])),
                "monodromy_rel_error": float(np.max(np.abs(m - m_ref)) / np.max(np.abs(m_ref))),
                "dp_rel_error": float(np.max(np.abs(dp - dp_ref)) / np.max(np.abs(dp_ref))),
                "y_error": float(np.max(np.abs(y - y_ref))),
                "leading_moduli_rel_error": float(np.max(np.abs(leading(m) - mu_ref) / mu_ref)),
            }
        rows.append(row)
        print(json.dumps(row, indent=1), flush=True)
    out = {"model": args.model, "sparsity": repr(case.sparsity), "rows": rows,
           "load_start": load0, "load_end": os.getloadavg()}
    path = HERE / "results" / f"variational_scheme_{args.model}.json"
    path.write_text(json.dumps(out, indent=1))
    print("wrote", path)


if __name__ == "__main__":
    main()
