"""The noise floor of the shooting residual along a hunting branch.

For a converged branch point `u = (s, T)` the residual `F(u, p)` is evaluated again at
`u + delta`, `delta` a random perturbation of 1e-15 relative to `1 + |u|` (round-off size,
far below anything the linearisation sees: `|J delta|` is ~1e-14). What comes back is not
the linear response but the flow's error: a different sequence of adaptive steps. The
corrector cannot converge more tightly than this floor (`corrector_tolerance`). The same
draws on the frozen step grid of the point (`CycleProblem(frozen_grid=True).freeze(u, p)`,
what `continue_cycles` corrects on above 20 states) measure what is left of it there.

    python benchmarks/residual_noise.py --model coach --v-range 20 160 [--draws 5]

-> `results/residual_noise_<model>.json`: per sampled branch point its speed, `max |F|`
at the point and the median and largest `max |F(u + delta) - F(u)|` over the draws,
adaptive and on the frozen grid (`frozen_*`).
"""

import argparse
import json
import pathlib
import statistics
import sys

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.critical._model import _unpack  # noqa: E402
from railjax.periodic._shooting import CycleProblem  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import _bench  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="coach")
    ap.add_argument("--v-range", nargs=2, type=float, default=(20.0, 160.0))
    ap.add_argument("--draws", type=int, default=5)
    ap.add_argument("--points", type=int, default=16, help="branch points sampled")
    ap.add_argument("--relative", type=float, default=1e-15)
    ap.add_argument("--max-steps", type=int, default=250,
                    help="critical_speeds' max_steps_cycles")
    ap.add_argument("--tag", default="")
    args = ap.parse_args()
    model = rj.vehicles.load(args.model)
    cs = rj.critical_speeds(model, v_range=tuple(args.v_range),
                            max_steps_cycles=args.max_steps)
    cb = cs.cycles
    k = int(cb.num_points)
    f, params, where = _unpack(model)
    problem = CycleProblem(f, params, where, cb.section, cb.flow)
    residual = eqx.filter_jit(lambda u, p: problem.residual(u, p))
    frozen = CycleProblem(f, params, where, cb.section, cb.flow, frozen_grid=True)
    freeze = eqx.filter_jit(lambda pr, u, p: pr.freeze(u, p))
    frozen_residual = eqx.filter_jit(lambda pr, u, p: pr.residual(u, p))
    rng = np.random.default_rng(0)
    rows = []
    for i in np.unique(np.linspace(0, k - 1, args.points).astype(int)):
        u = jnp.concatenate([cb.y0[i], cb.period[i][None]])
        p = jnp.asarray(cb.p[i])
        r0 = np.asarray(residual(u, p))
        on_grid = freeze(frozen, u, p)
        g0 = np.asarray(frozen_residual(on_grid, u, p))
        diffs, frozen_diffs = [], []
        for _ in range(args.draws):
            delta = rng.standard_normal(u.shape) * args.relative * (1 + np.abs(np.asarray(u)))
            diffs.append(float(np.max(np.abs(np.asarray(residual(u + delta, p)) - r0))))
            frozen_diffs.append(float(np.max(np.abs(
                np.asarray(frozen_residual(on_grid, u + delta, p)) - g0))))
        rows.append({"index": int(i), "p": float(p), "residual": float(np.max(np.abs(r0))),
                     "noise_median": statistics.median(diffs), "noise_max": max(diffs),
                     "frozen_residual": float(np.max(np.abs(g0))),
                     "frozen_noise_median": statistics.median(frozen_diffs),
                     "frozen_noise_max": max(frozen_diffs)})
        r = rows[-1]
        print(f"point {i:4d}  v = {float(p):8.3f} m/s  |F| = {r['residual']:.1e}  "
              f"noise median {r['noise_median']:.1e}, max {r['noise_max']:.1e}; frozen grid "
              f"|F| = {r['frozen_residual']:.1e}, noise median {r['frozen_noise_median']:.1e}, "
              f"max {r['frozen_noise_max']:.1e}", flush=True)
    ap_tag = f"_{args.tag}" if args.tag else ""
    out = _bench.HERE / "results" / f"residual_noise_{args.model}{ap_tag}.json"
    out.write_text(json.dumps({"model": args.model, "relative": args.relative,
                               "draws": args.draws, "points": rows}, indent=1))
    print("wrote", out)


if __name__ == "__main__":
    main()
