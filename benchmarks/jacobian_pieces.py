"""What one coarse variational Jacobian of a large model costs, piece by piece.

At the flange-contact hunting motion of `step_anatomy.py` (coach-3d, 150 m/s, a period of
about 0.17 s), warm, medians of `--repeats` with the variants alternated in one process:

- loops of `--loop` evaluations inside one compiled program: the vector field, the coloured
  linearisations of one stage, the product `J @ Phi` with one row width for all rows (the
  layout before v23, rebuilt here) and with the rows grouped by their counts (railjax's),
  and the whole variational right-hand side with either product;
- Tsit5's stage arithmetic on the `(n, n + 1)` sensitivity: a trivial right-hand side on
  the coarse grid of the Jacobian;
- the coarse Jacobian itself (`CycleProblem.coarse().residual_and_jacobian`) with the
  largest-first colouring and with railjax's (the fewer of DSATUR and largest-first).

    python benchmarks/jacobian_pieces.py [--model coach-3d] [--repeats 5]

Run it on one CPU (`taskset -c 0`) to keep XLA's thread pool out of the numbers.
-> `results/jacobian_pieces_<model>.json`.
"""

import json
import os
import pathlib
import statistics
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from step_anatomy import FlangeCase  # noqa: E402

from railjax.periodic._flow import GridSteps  # noqa: E402
from railjax.periodic._sensitivity import JacobianSparsity  # noqa: E402
from railjax.periodic._shooting import coarser_grid  # noqa: E402

HERE = pathlib.Path(__file__).parent


def median_time(fn, args, repeats):
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return float(statistics.median(times))


def one_width_product(sp: JacobianSparsity):
    """`J @ phi` with every row padded to the largest row count (railjax before v23)."""
    r = sp.max_row_nonzeros
    cols = np.zeros((sp.n, r), dtype=np.int32)
    mask = np.zeros((sp.n, r))
    for i in range(sp.n):
        js = np.nonzero(sp.pattern[i])[0]
        cols[i, : js.size] = js
        mask[i, : js.size] = 1.0
    colors = sp.colors[cols].astype(np.int32)
    rows = np.arange(sp.n)[:, None]

    def product(compressed, phi):
        values = compressed[rows, colors] * jnp.asarray(mask, compressed.dtype)
        out = values[:, 0, None] * phi[cols[:, 0]]
        for k in range(1, r):
            out = out + values[:, k, None] * phi[cols[:, k]]
        return out

    return product


def largest_first(sp: JacobianSparsity) -> JacobianSparsity:
    """`sp` with the largest-first greedy colouring alone (railjax before v23)."""
    p = sp.pattern.astype(np.int64)
    conflict = (p.T @ p) > 0
    np.fill_diagonal(conflict, False)
    colors = -np.ones(sp.n, dtype=np.int64)
    for j in np.argsort(-sp.pattern.sum(axis=0), kind="stable"):
        taken = np.zeros(sp.n + 1, dtype=bool)
        taken[colors[conflict[j] & (colors >= 0)]] = True
        colors[j] = int(np.argmin(taken))
    out = JacobianSparsity(sp.pattern)
    colors.setflags(write=False)
    object.__setattr__(out, "colors", colors)
    return out


def main():
    ap = FlangeCase.arguments(__doc__.splitlines()[0])
    ap.add_argument("--loop", type=int, default=2000)
    args = ap.parse_args()
    load0 = os.getloadavg()
    case = FlangeCase.from_args(args)
    f, params, n, sp = case.f, case.params, case.n, case.sparsity
    where = case.problem.where
    sp_lf = largest_first(sp)
    rows = {"n_states": n, "nonzeros": int(sp.pattern.sum()), "colours": sp.num_colors,
            "colours_largest_first": sp_lf.num_colors,
            "largest_row": sp.max_row_nonzeros,
            "slots_grouped": int(sum(c.size for _, c, _, _ in sp._slots()[0])),
            "slots_one_width": n * sp.max_row_nonzeros}

    # Loops inside one compiled program.
    yj = jnp.asarray(case.y)
    p0 = where(params)
    seeds = jnp.asarray(sp.seeds())
    k = sp.num_colors
    phi0 = jnp.eye(n, n + 1) + 1e-3

    def lins(y):
        def g(z, q):
            return f(0.0, z, eqx.tree_at(where, params, q))

        dys = jnp.concatenate([seeds, jnp.zeros((1, n))])
        dps = jnp.concatenate([jnp.zeros((k,)), jnp.ones((1,))])
        return jax.vmap(lambda dy, dp: jax.jvp(g, (y, p0), (dy, dp)), out_axes=(None, 0))(
            dys, dps)

    def rhs(product):
        def body(_, c):
            fy, lin = lins(c[0])
            d = product(lin[:k].T, c[1]).at[:, n].add(lin[k])
            return c[0] + 1e-9 * fy, c[1] + 1e-9 * d
        return body

    comp = jnp.asarray(np.random.default_rng(0).standard_normal((n, k)))
    loops = {
        "field_us": lambda _, c: (c[0] + 1e-9 * f(0.0, c[0], params), c[1]),
        "linearisations_us": lambda _, c: (c[0] + 1e-9 * lins(c[0])[1][3], c[1]),
        "product_one_width_us": lambda _, c: (
            c[0], c[1] + 1e-9 * one_width_product(sp)(comp * c[1][0, 0], c[1])),
        "product_grouped_us": lambda _, c: (c[0], c[1] + 1e-9 * sp.matmul(comp * c[1][0, 0],
                                                                           c[1])),
        "rhs_one_width_us": rhs(one_width_product(sp)),
        "rhs_grouped_us": rhs(sp.matmul),
    }
    for name, body in loops.items():
        fn = jax.jit(lambda y, ph, body=body: jax.lax.fori_loop(0, args.loop, body, (y, ph)))
        rows[name] = 1e6 * median_time(fn, (yj, phi0), args.repeats) / args.loop

    # The coarse Jacobian, and the stage arithmetic on its grid.
    u, p = case.u, case.p

    def coarse_jacobian(sparsity):
        pr = case.with_sparsity(sparsity)
        grid = jax.jit(lambda u, p: pr.freeze(u, p).grid)(u, p)
        return jax.jit(lambda g, u, p: case.on(pr, g).coarse().residual_and_jacobian(u, p)[1]), \
            grid

    fa, ga = coarse_jacobian(sp_lf)
    fb, gb = coarse_jacobian(sp)
    ja, jb = fa(ga, u, p), fb(gb, u, p)
    rows["jacobians_rel_difference"] = float(jnp.max(jnp.abs(ja - jb)) / jnp.max(jnp.abs(ja)))
    ta, tb = [], []
    for _ in range(args.repeats):
        ta.append(median_time(fa, (ga, u, p), 1))
        tb.append(median_time(fb, (gb, u, p), 1))
    rows["jacobian_largest_first_s"] = float(statistics.median(ta))
    rows["jacobian_s"] = float(statistics.median(tb))
    coarse = coarser_grid(gb, case.stride)
    rows["coarse_steps"] = int(jnp.sum(coarse < 1.0))

    def trivial(t, s, a):
        return -s[0], -s[1]

    def stages(g, y, phi):
        t1 = jnp.asarray(args.period)
        return dfx.diffeqsolve(dfx.ODETerm(trivial), dfx.Tsit5(), 0.0, t1, None, (y, phi),
                               saveat=dfx.SaveAt(t1=True), stepsize_controller=GridSteps(t1 * g),
                               adjoint=dfx.ForwardMode(), max_steps=case.flow.max_steps,
                               throw=False).ys[1][-1]

    rows["stage_arithmetic_s"] = median_time(jax.jit(stages), (coarse, yj, phi0), args.repeats)
    out = {"model": args.model, "speed": args.speed, **rows, "load_start": load0,
           "load_end": os.getloadavg()}
    for key, value in out.items():
        print(f"{key}: {value}")
    path = HERE / "results" / f"jacobian_pieces_{args.model}.json"
    path.write_text(json.dumps(out, indent=1))
    print("wrote", path)


if __name__ == "__main__":
    main()
