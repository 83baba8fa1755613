"""Why train-2's hunting branch crawls below 94 m/s: noise or conditioning?

`rj.critical_speeds(rj.vehicles.load("train-2"), max_steps_cycles=N, locate=())`, then at the
last accepted point: the shooting residual's noise (`F(u + delta) - F(u) - G_u delta` for 4
random `delta` of 1e-14 relative, as `continue_cycles`' noise watch measures it), the
singular values of the shooting Jacobian `G_u`, and the leading Floquet multipliers.

    python benchmarks/train2_crawl.py [--steps 40]

-> `results/train2_crawl.json`. (The figures in benchmarks/README.md came from a scratch
version of this script with the same computations, printed instead of saved.)
"""

import argparse
import json
import pathlib
import time

import jax

jax.config.update("jax_enable_x64", True)

import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.continuation._problem import StableLens  # noqa: E402
from railjax.periodic._shooting import CycleProblem  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    model = rj.vehicles.load("train-2")
    points, t0 = [], time.perf_counter()

    def keep(state):
        if bool(state.accepted):
            points.append((np.asarray(state.u), float(state.p), np.asarray(state.jac),
                           int(state.num_newton)))

    cs = rj.critical_speeds(model, v_range=(20.0, 160.0), max_steps_cycles=args.steps,
                            callback=keep, locate=())
    cb = cs.cycles
    u_last, p_last, jac, _ = points[-1]
    par = eqx.tree_at(model.speed, model.params, jnp.asarray(np.float64(p_last)))
    problem = CycleProblem(model.vector_field, par, StableLens(model.speed), cb.section,
                           cb.flow)
    residual = eqx.filter_jit(lambda pr, u, p: pr.residual(u, p))
    u, p = jnp.asarray(u_last), jnp.asarray(np.float64(p_last))
    f0 = np.asarray(residual(problem, u, p))
    m = u.shape[0]
    rng = np.random.default_rng(0)
    noise = []
    for _ in range(4):
        d = 1e-14 * np.maximum(np.abs(u_last), 1.0) * rng.standard_normal(m)
        df = np.asarray(residual(problem, u + jnp.asarray(d), p)) - f0 - jac[:, :m] @ d
        noise.append(float(np.max(np.abs(df))))
    sv = np.linalg.svd(jac[:, :m], compute_uv=False)
    mult = np.asarray(cb.multipliers[int(cb.num_points) - 1])
    mult = mult[np.argsort(-np.abs(mult))][:6]
    out = {"date_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()), "steps": args.steps,
           "p": [pt[1] for pt in points], "jacobians": [pt[3] for pt in points],
           "v_lin": float(cs.v_lin), "result": str(cs.result), "noise": noise,
           "residual": float(np.max(np.abs(f0))), "sigma_min": float(sv[-1]),
           "sigma_max": float(sv[0]), "multipliers_re": mult.real.tolist(),
           "multipliers_im": mult.imag.tolist(), "wall_s": time.perf_counter() - t0}
    (HERE / "results" / "train2_crawl.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k not in ("p", "jacobians")}))


if __name__ == "__main__":
    main()
