"""What the shooting flow's tolerance buys on coach-3d: steps per period and the Floquet
multipliers of the corrector's Jacobians.

At the hunting motion of `step_anatomy.FlangeCase` (every wheelset shifted 4 mm, simulated
3 s; at 150 m/s in flange contact, at 70 m/s clear of it; a period of about 0.17 s from
there), for each shooting tolerance (Tsit5, `atol = rtol / 100`) and step-size controller
(diffrax's integral one, and the PI one `pcoeff = 0.3, icoeff = 0.4`):

- the steps of the frozen grid (`CycleProblem.freeze`, the adaptive steps of one period);
- the shooting Jacobian from the variational equations on that whole grid and on its
  every `r`-th step (`jacobian_stride`, the corrector's coarse Jacobian with the Jacobian
  flow 100x looser: r = 2.5), and the relative error of the four leading Floquet
  multipliers' moduli against the whole-grid Jacobian at rtol 1e-12.

    python benchmarks/shooting_tolerance.py [--model coach-3d] [--speeds 70 150]

-> `results/shooting_tolerance_<model>.json`. No timings: the counts and errors do not
depend on the machine's load.
"""

import argparse
import dataclasses
import json
import os
import pathlib

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import diffrax as dfx  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from step_anatomy import FlangeCase  # noqa: E402

import railjax as rj  # noqa: E402
from railjax.periodic._cycle_branch import jacobian_flow_for, jacobian_stride_for  # noqa: E402
from railjax.periodic._shooting import coarser_grid  # noqa: E402

HERE = pathlib.Path(__file__).parent
CONTROLLERS = {"I": (0.0, 1.0), "PI": (0.3, 0.4)}


def leading_multipliers(case, rtol, controller, strided):
    """(moduli of the 4 leading multipliers, grid steps) of the shooting Jacobian."""
    pcoeff, icoeff = CONTROLLERS[controller]
    flow = rj.Flow(dfx.Tsit5(), rtol=rtol, atol=rtol / 100, pcoeff=pcoeff, icoeff=icoeff)
    jflow = jacobian_flow_for("auto", flow, case.n)
    stride = jacobian_stride_for(flow, jflow)
    problem = dataclasses.replace(case.problem, flow=flow, jacobian_flow=jflow,
                                  jacobian_stride=stride)
    grid = jax.jit(lambda u, p: problem.freeze(u, p).grid)(case.u, case.p)
    fine_steps = int(jnp.sum(grid < 1))
    if strided:
        grid = coarser_grid(grid, stride)
    on = dataclasses.replace(problem, grid=grid, jacobian_grid=grid, on_jacobian_grid=True)
    _, jac = jax.jit(lambda u, p: on.residual_and_jacobian(u, p))(case.u, case.p)
    jac = np.asarray(jac)
    mu = np.linalg.eigvals(jac[:-1, :-2] + np.eye(case.n))
    return np.sort(np.abs(mu))[::-1][:4], fine_steps, int(jnp.sum(grid < 1)), stride


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="coach-3d")
    ap.add_argument("--speeds", type=float, nargs="+", default=[70.0, 150.0])
    args = ap.parse_args()
    rows = []
    for speed in args.speeds:
        case = FlangeCase(args.model, speed)
        ref, ref_steps, _, _ = leading_multipliers(case, 1e-12, "I", strided=False)
        print(f"{speed} m/s: reference (rtol 1e-12, whole grid, {ref_steps} steps) "
              f"|mu| = {np.round(ref, 6)}")
        for controller in CONTROLLERS:
            for rtol in (1e-10, 1e-9):
                for strided in (False, True):
                    mu, fine, used, stride = leading_multipliers(case, rtol, controller,
                                                                 strided)
                    err = np.abs(mu - ref) / ref
                    rows.append({"speed": speed, "controller": controller, "rtol": rtol,
                                 "jacobian_grid": f"every {stride:.2f}th step" if strided
                                 else "whole", "fine_steps": fine, "jacobian_steps": used,
                                 "leading_moduli": mu.tolist(),
                                 "relative_error": err.tolist()})
                    print(f"  {controller:2s} rtol {rtol:g} {rows[-1]['jacobian_grid']:>18s}: "
                          f"{fine} steps ({used} for the Jacobian), |mu| error "
                          + " ".join(f"{e:.1e}" for e in err))
        rows.append({"speed": speed, "reference": ref.tolist(), "reference_steps": ref_steps})
    out = HERE / "results" / f"shooting_tolerance_{args.model}.json"
    out.write_text(json.dumps({"model": args.model, "rows": rows}, indent=1))
    print("wrote", out)


if __name__ == "__main__":
    main()
