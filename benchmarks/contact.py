"""Benchmark of railjax.contact: table build and one contact + creep evaluation.

Measures (float64, CPU unless JAX_PLATFORMS says otherwise):

1. building the S1002 / UIC60 (1:40) contact table over y = +-12 mm at 0.01 mm (2401 shifts):
   compile time of the first call, then the median of repeated builds;
2. one wheelset contact + creep evaluation inside a jitted vector-field-like function
   (table lookup at y, Hertz semi-axes scaled to the wheel loads, Polach creep forces on both
   wheels, flange spring), unbatched (one call) and batched (vmap over many wheelsets, time
   per wheelset). Compile time reported separately.

Run: `python benchmarks/contact.py [--repeat 7] [--batch 1024]`.
"""

import argparse
import os
import platform
import timeit

os.environ.setdefault("EQX_ON_ERROR", "nan")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import railjax.contact as rc  # noqa: E402


def build(wheel, rail):
    table = rc.contact_geometry(wheel, rail, y=np.linspace(-0.012, 0.012, 2401))
    return jax.block_until_ready(table)


def make_field(table, law, flange):
    """A vector-field-like contact evaluation: state -> forces of one wheelset."""

    def field(state):
        y, creep_x, creep_y, spin, load = state[0], state[1], state[2], state[3], state[4]
        s = table(y)
        scale = (load / table.normal_load) ** (1.0 / 3.0)
        fl = law(creep_x, creep_y, spin, load, s.left.a * scale, s.left.b * scale, 8.2e10,
                 0.28, 0.3)
        fr = law(creep_x, -creep_y, -spin, load, s.right.a * scale, s.right.b * scale, 8.2e10,
                 0.28, 0.3)
        lateral = fl.fy + fr.fy + load * (jnp.tan(s.left.angle) - jnp.tan(s.right.angle))
        return jnp.stack([fl.fx + fr.fx, lateral + flange(y), fl.mz + fr.mz, s.delta_r, s.roll])

    return field


def median_time(fn, repeat, number):
    times = timeit.repeat(fn, repeat=repeat, number=number)
    return float(np.median(times)) / number


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--batch", type=int, default=1024)
    args = parser.parse_args()

    print(f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, float64")
    wheel, rail = rc.s1002(), rc.uic60(1 / 40)

    t0 = timeit.default_timer()
    table = build(wheel, rail)
    first = timeit.default_timer() - t0
    run = median_time(lambda: build(wheel, rail), args.repeat, 1)
    print(f"table build S1002/UIC60, 2401 shifts x {wheel.spline.num_knots} wheel knots: "
          f"first call (with compile) {first:.2f} s, median {run:.3f} s "
          f"(target <= 2 s; repeat={args.repeat})")

    field = make_field(table, rc.Polach(), rc.FlangeContact(1.0e7, 0.0075, 1e-4))
    state = jnp.array([0.003, 1e-4, -2e-4, 0.05, 7.5e4])
    batch = jnp.tile(state, (args.batch, 1)).at[:, 0].set(jnp.linspace(-0.01, 0.01, args.batch))

    def in_graph(states):
        # The same evaluation repeated inside one compiled program (as in a vector field that
        # is part of a larger jitted step): no per-call dispatch.
        return jax.lax.scan(lambda c, st: (c + field(st), None), jnp.zeros(5), states)[0]

    cases = (
        ("one wheelset, one jitted call (includes dispatch)", jax.jit(field), state, 1, 2000),
        (f"one wheelset, in-graph (lax.scan over {args.batch})", jax.jit(in_graph), batch,
         args.batch, 20),
        (f"vmapped over {args.batch} wheelsets", jax.jit(jax.vmap(field)), batch, args.batch, 50),
    )
    for label, fn, arg, per, number in cases:
        t0 = timeit.default_timer()
        jax.block_until_ready(fn(arg))
        compile_time = timeit.default_timer() - t0
        t = median_time(lambda: jax.block_until_ready(fn(arg)), args.repeat, number)
        print(f"contact + Polach creep + flange, {label}: compile {compile_time:.2f} s, "
              f"median {t / per * 1e6:.2f} us per wheelset (target <= 20 us)")


if __name__ == "__main__":
    main()
