"""The shooting Jacobian by coloured variational equations against `jax.jacfwd` through the solve.

For each model at 1.1 times its linear critical speed, on a hunting-like trajectory (the
centred equilibrium plus 3 mm of its leading oscillatory mode at the leading wheelset, one
period of that mode, as in `scale.py`): the sparsity of the vector field's Jacobian
(detected by `rj.periodic.detect_sparsity` from 16 states around the start, the way
`continue_cycles(jacobian_sparsity="auto")` does it), its colouring, and the cost of one
`CycleProblem.residual_and_jacobian` (residual at rtol 1e-10, Jacobian at the "auto"
Jacobian flow, rtol 1e-8: what the corrector evaluates once per branch point) with the
dense `jacfwd` path and with the coloured variational equations (`J @ Phi` from the
row-compressed pattern, and by forming `J` as before 2026-12-22); warm medians, first call
(compilation) separately, and the largest difference between the two Jacobians.

    python benchmarks/variational.py                       # -> results/variational.json
    python benchmarks/variational.py --models coach coach-3d --repeats 5
"""

import argparse
import json
import os
import pathlib
import platform
import time

os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _bench import hunting_start, v_lin  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.continuation._problem import StableLens  # noqa: E402
from railjax.periodic import (  # noqa: E402
    CycleProblem,
    JacobianSparsity,
    PoincareSection,
    detect_sparsity,
)

HERE = pathlib.Path(__file__).parent


class DenseProduct(JacobianSparsity):
    """The colouring of `JacobianSparsity`, `J @ Phi` by forming `J` (before 2026-12-22)."""

    def matmul(self, compressed, phi):
        return self.decompress(compressed) @ phi

    # A static field of the jitted problem: compare unequal to the plain pattern, so that
    # the two variants compile two programs.
    def __eq__(self, other):
        return type(other) is DenseProduct and super().__eq__(other)

    def __hash__(self):
        return hash(("dense product", super().__hash__()))


def measure(name, repeats):
    model = rj.vehicles.load(name)
    f = model.vector_field
    params, y0, period, _ = hunting_start(model, 1.1 * v_lin(name), 3e-3)
    n = y0.shape[0]
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    jflow = rj.Flow(dfx.Tsit5(), rtol=1e-8, atol=1e-10)
    rng = np.random.default_rng(0)
    states = np.asarray(y0)[None] + 1e-3 * rng.standard_normal((16, n))
    t0 = time.perf_counter()
    sp = detect_sparsity(f, params, states)
    t_detect = time.perf_counter() - t0
    k = model.layout.index("y_ws1" if "y_ws1" in model.state_names else "y_ws1_c1")
    section = PoincareSection(index=k, value=0.0)
    u = jnp.concatenate([jnp.asarray(y0), jnp.asarray([period])])
    p = model.speed(params)
    both = eqx.filter_jit(lambda prob, u, p: prob.residual_and_jacobian(u, p))
    row = {"model": name, "n": n, "nonzeros": int(sp.pattern.sum()),
           "colors": sp.num_colors, "detect_s": t_detect,
           "tangents_dense": n + 2, "tangents_coloured": sp.num_colors + 1}
    jacs = {}
    variants = (("coloured", sp), ("coloured_dense_product", DenseProduct(sp.pattern)),
                ("dense", None))
    for label, sparsity in variants:
        prob = CycleProblem(f, params, StableLens(model.speed), section, flow,
                            jacobian_flow=jflow, jacobian_sparsity=sparsity)
        t0 = time.perf_counter()
        out = jax.block_until_ready(both(prob, u, p))
        first = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            out = jax.block_until_ready(both(prob, u, p))
            times.append(time.perf_counter() - t0)
        jacs[label] = np.asarray(out[1])
        row[f"{label}_first_s"] = first
        row[f"{label}_s"] = float(np.median(times))
        print(f"{name:12s} n={n:3d} {label:22s} first {first:7.2f} s  median "
              f"{row[f'{label}_s']:7.3f} s", flush=True)
    row["ratio_dense_over_coloured"] = row["dense_s"] / row["coloured_s"]
    row["ratio_dense_product_over_sparse"] = row["coloured_dense_product_s"] / row["coloured_s"]
    row["max_row_nonzeros"] = sp.max_row_nonzeros
    row["max_abs_difference"] = float(np.max(np.abs(jacs["coloured"] - jacs["dense"])))
    row["max_abs_jacobian"] = float(np.max(np.abs(jacs["dense"])))
    print(f"{name:12s} colours {sp.num_colors} of {n}, dense/coloured "
          f"{row['ratio_dense_over_coloured']:.2f}x, max |difference| "
          f"{row['max_abs_difference']:.2e} of {row['max_abs_jacobian']:.1f}", flush=True)
    return row


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["bogie-s1002", "coach", "coach-3d",
                                                    "train-2"])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(HERE / "results" / "variational.json"))
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows = [measure(m, args.repeats) for m in args.models]
    meta = {"cpu": platform.processor(), "cores": os.cpu_count(), "loadavg_start": load0,
            "loadavg_end": os.getloadavg(), "repeats": args.repeats, "rows": rows}
    pathlib.Path(args.out).write_text(json.dumps(meta, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
