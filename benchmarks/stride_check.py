"""The strided Jacobian grid's check (`CycleProblem.strided_grid_agrees`) at train-2's fold.

`critical_speeds(train-2)` with the defaults runs its first `--points` accepted points
(the branch starts at the Hopf point, 94.50 m/s, and its fourth fold, 94.46 m/s, is near
point 40); at every `--every`-th of them the point's frozen grid is made and compared:

- the check's difference `|M_s v1 - M v1| / |M v1|` for the strides 2.5 (the default),
  1.58 and 1.25 (`M_s`: the monodromy on every `r`-th step of the fine grid, `M`: on the
  fine grid, `v1 = M_s v0 / |M_s v0|`, `v0` fixed and random);
- the leading multiplier moduli of the "stages" Jacobian on the strided grid and on the
  whole one (the exact derivative of the fine map);
- warm wall times (median of 3) of the check, one fine residual, a strided and a whole
  Jacobian.

    python benchmarks/stride_check.py [--model train-2] [--points 50] [--every 5]
                                      [--kernel-store DIR]   # -> stdout
"""

import argparse
import dataclasses
import os
import pathlib
import sys
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import equinox as eqx  # noqa: E402
import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.periodic import _cycle_branch  # noqa: E402
from railjax.periodic._shooting import coarser_grid  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import _bench  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default="train-2")
    ap.add_argument("--points", type=int, default=50)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--kernel-store", default=None)
    args = ap.parse_args()
    if args.kernel_store:
        rj.use_kernel_store(args.kernel_store)
    cap = {}
    run = _cycle_branch.run_continuation

    def spy(problem, alg, *a, **kw):
        cap["problem"] = problem
        return run(problem, alg, *a, **kw)

    _cycle_branch.run_continuation = spy
    points = []

    def callback(state):
        if bool(state.accepted):
            points.append((np.asarray(state.u), float(state.p)))
        return len(points) >= args.points

    t0 = time.time()
    rj.critical_speeds(rj.vehicles.load(args.model), v_range=(20.0, 160.0), callback=callback)
    print(f"{args.model}: {len(points)} points in {time.time() - t0:.0f} s", flush=True)
    problem = cap["problem"]
    n = points[0][0].shape[0] - 1

    freeze = eqx.filter_jit(lambda pb, u, p: pb.freeze(u, p))
    both = eqx.filter_jit(lambda pb, u, p: pb.residual_and_jacobian(u, p))
    residual = eqx.filter_jit(lambda pb, u, p: pb.residual(u, p))
    agrees = eqx.filter_jit(lambda pb, u, p, g, s: pb.strided_grid_agrees(u, p, g, s))

    gap = eqx.filter_jit(lambda pb, u, p, r: pb.strided_grid_gap(u, p, pb.grid,
                                                                 coarser_grid(pb.grid, r)))

    def moduli(jac):
        mu = np.abs(np.linalg.eigvals(np.asarray(jac)[:n, :n] + np.eye(n)))
        return np.sort(mu)[::-1]

    print("point, p [m/s], check difference at stride 2.5 / 1.58 / 1.25, kept, leading "
          "|mu| strided (stride 2.5) | whole; times [s]: check, fine residual, strided "
          "Jacobian, whole Jacobian")
    for i in range(0, len(points), args.every):
        u, p = (jnp.asarray(x) for x in points[i])
        frozen = freeze(problem, u, p)
        strided = dataclasses.replace(
            frozen, jacobian_grid=coarser_grid(frozen.grid, problem.jacobian_stride)).coarse()
        whole = frozen.coarse(whole=True)
        gaps = [float(gap(frozen, u, p, jnp.asarray(r)))
                for r in (problem.jacobian_stride, 1.58, 1.25)]
        kept = bool(agrees(frozen, u, p, frozen.grid, strided.grid))
        mu_s, mu_w = moduli(both(strided, u, p)[1]), moduli(both(whole, u, p)[1])
        times = [_bench.timed(fn, *fa, repeats=3)[1] for fn, fa in [
            (agrees, (frozen, u, p, frozen.grid, strided.grid)),
            (residual, (frozen, u, p)), (both, (strided, u, p)), (both, (whole, u, p))]]
        print(f"{i + 1:3d} {float(p):8.4f}  {gaps[0]:.1e} {gaps[1]:.1e} {gaps[2]:.1e} "
              f"{'yes' if kept else 'no ':3s}  {np.round(mu_s[:4], 4)} | "
              f"{np.round(mu_w[:4], 4)};  " + " ".join(f"{t:.3f}" for t in times), flush=True)


if __name__ == "__main__":
    main()
