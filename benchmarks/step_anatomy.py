"""What one continuation step of a large model's cycle branch costs, piece by piece.

At coach-3d's flange-contact hunting motion of `flange_steps.py` (150 m/s, one period of
about 0.17 s from its end state; the pieces are those of a branch point there, the state
need not be an exact cycle), the shooting problem as `continue_cycles` builds it above 20
states (frozen step grid, coloured variational Jacobians on every 2.5th step of it, Jacobian
flow 100x looser), jit-compiled, warm, median of `--repeats`:

- `freeze`: the adaptive step grid at the predicted point (one Tsit5 rtol 1e-10 solve);
- the residual on that grid (a fine chord iteration) and on the Jacobians' coarse grid (a
  coarse one, `Chord(coarse=True)`);
- the coarse level's `residual_and_jacobian` (the variational solve alone, whose end point
  is the coarse residual: a Jacobian of the two-level corrector) and the fine problem's
  (with the fine residual beside it: a Newton iteration of the one-level corrector);
- `observe` (the Floquet multipliers and the amplitude integration).

    python benchmarks/step_anatomy.py [--model coach-3d] [--speed 150] [--repeats 5]

-> `results/step_anatomy_<model>.json`. A step's cost is then about `freeze + k_c coarse
+ k_f fine + coarse Jacobian + observe` for a converged coarse chord of `k_c` and `k_f`
iterations, against `freeze + k fine + residual_and_jacobian + observe` without the
coarse level.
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
import equinox as eqx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.continuation._problem import StableLens  # noqa: E402
from railjax.periodic._cycle_branch import (  # noqa: E402
    _sample_states,
    default_shooting_flow,
    jacobian_flow_for,
    jacobian_stride_for,
)
from railjax.periodic._sensitivity import sparsity_for  # noqa: E402
from railjax.periodic._shooting import CycleProblem  # noqa: E402

HERE = pathlib.Path(__file__).parent


def hunting_state(model, params, span=3.0):
    """Every wheelset shifted 4 mm, simulated `span` s (Tsit5, rtol 1e-8)."""
    y0 = np.array(model.y0())
    for i, name in enumerate(model.state_names):
        if name.startswith("y_ws"):
            y0[i] = 0.004
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-8, atol=1e-10)
    return np.asarray(flow.flow(model.vector_field, jnp.asarray(y0), params, span))


def timed(fn, args, repeats):
    out = jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return out, float(statistics.median(times))


class FlangeCase:
    """The shooting problem of a branch point at the hunting motion of `hunting_state`, as
    `continue_cycles` builds it above 20 states: frozen grid, coloured variational Jacobians
    on every `stride`-th step (Jacobian flow 100x looser). `u`, `p`: the point's unknowns
    and speed; `on(grid)`: the problem on a grid."""

    def __init__(self, model_name="coach-3d", speed=150.0, period=0.17, sparsity=None,
                 flow=None):
        self.model = rj.vehicles.load(model_name)
        self.params = self.model.with_speed(speed).params
        self.f = self.model.vector_field
        self.y = hunting_state(self.model, self.params)
        self.n = n = self.y.shape[0]
        idx = next(i for i, name in enumerate(self.model.state_names)
                   if name.startswith("y_ws"))
        self.section = rj.periodic.PoincareSection(index=idx,
                                                   value=jnp.asarray(float(self.y[idx])))
        # The default shooting flow (v24: rtol 1e-9 above 20 states; the v23 and earlier
        # numbers of these scripts were measured at 1e-10, `--rtol 1e-10`).
        self.flow = default_shooting_flow(n) if flow is None else flow
        self.jflow = jacobian_flow_for("auto", self.flow, n)
        self.stride = jacobian_stride_for(self.flow, self.jflow)
        self.sparsity = sparsity_for("auto", self.jflow, self.f, self.params,
                                     _sample_states([self.y]), n)
        self.problem = self.with_sparsity(self.sparsity)
        self.u = jnp.asarray(np.concatenate([self.y, [period]]))
        self.p = jnp.asarray(np.float64(speed))

    def with_sparsity(self, sparsity):
        return CycleProblem(self.f, self.params, StableLens(self.model.speed), self.section,
                            self.flow, jacobian_flow=self.jflow, jacobian_sparsity=sparsity,
                            frozen_grid=True, jacobian_stride=self.stride)

    @staticmethod
    def arguments(description) -> argparse.ArgumentParser:
        """The command line of a script on this case: model, speed, period, repeats."""
        ap = argparse.ArgumentParser(description=description)
        ap.add_argument("--model", default="coach-3d")
        ap.add_argument("--speed", type=float, default=150.0)
        ap.add_argument("--period", type=float, default=0.17)
        ap.add_argument("--repeats", type=int, default=5)
        ap.add_argument("--rtol", type=float, default=None,
                        help="the shooting flow's rtol (Tsit5, atol = rtol / 100); default: "
                             "continue_cycles' default_shooting_flow")
        return ap

    @classmethod
    def from_args(cls, args) -> "FlangeCase":
        flow = None if args.rtol is None else rj.Flow(dfx.Tsit5(), rtol=args.rtol,
                                                      atol=args.rtol / 100)
        return cls(args.model, args.speed, args.period, flow=flow)

    @staticmethod
    def on(problem, grid):
        return eqx.tree_at(lambda pr: pr.grid, problem, grid, is_leaf=lambda x: x is None)


def main():
    args = FlangeCase.arguments(__doc__.splitlines()[0]).parse_args()
    load0 = os.getloadavg()
    case = FlangeCase.from_args(args)
    problem, u, p, n, stride, sparsity = (case.problem, case.u, case.p, case.n, case.stride,
                                          case.sparsity)

    def on(grid):
        return case.on(problem, grid)

    rows = {}
    grid, rows["freeze_s"] = timed(jax.jit(lambda u, p: problem.freeze(u, p).grid), (u, p),
                                   args.repeats)
    coarse_grid = on(grid).coarse().grid
    _, rows["fine_residual_s"] = timed(jax.jit(lambda g, u, p: on(g).residual(u, p)),
                                       (grid, u, p), args.repeats)
    _, rows["coarse_residual_s"] = timed(jax.jit(lambda g, u, p: on(g).residual(u, p)),
                                         (coarse_grid, u, p), args.repeats)
    jac, rows["coarse_jacobian_s"] = timed(
        jax.jit(lambda g, u, p: on(g).coarse().residual_and_jacobian(u, p)[1]), (grid, u, p),
        args.repeats)
    _, rows["residual_and_jacobian_s"] = timed(
        jax.jit(lambda g, u, p: on(g).residual_and_jacobian(u, p)), (grid, u, p),
        args.repeats)
    _, rows["observe_s"] = timed(jax.jit(lambda g, u, p, j: on(g).observe(u, p, j)),
                                 (grid, u, p, jac[:, :-1]), args.repeats)
    rows["fine_steps"] = int(jnp.sum(grid < 1.0))
    rows["coarse_steps"] = int(jnp.sum(coarse_grid < 1.0))
    out = {"model": args.model, "n_states": n, "speed": args.speed, "period": args.period,
           "stride": stride, "sparsity": repr(sparsity), **rows,
           "load_start": load0, "load_end": os.getloadavg()}
    for k, v in out.items():
        print(f"{k}: {v}")
    path = HERE / "results" / f"step_anatomy_{args.model}.json"
    path.write_text(json.dumps(out, indent=1))
    print("wrote", path)


if __name__ == "__main__":
    main()
