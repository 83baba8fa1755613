"""The three benchmark problems, each in the forms the tools need, with their oracles.

- `hopf`: the exact subcritical Hopf problem with a fold of cycles (tests/helpers.py
  `hopf_cartesian`, `subcritical_cycle`): r' = r (mu + 2 r^2 - r^4), theta' = 1 + 0.1 r^2.
  Hopf at mu = 0, cycles r^2 = 1 -+ sqrt(1 + mu), fold of cycles at mu = -1 (r = 1).
- `stiff`: the same with a fast state z' = -1000 (z - r^2) feeding g = mu + 2 z - r^4
  (`stiff_hopf_field`, `stiff_cycle`): the same cycles, a fast multiplier exp(-1000 T) ~ 0.
- `w1`: the suspended wheelset `rjx-w1` in the speed V. No closed form: the Hopf speed is
  checked against an independent eigenvalue root (brentq on the leading real part of the
  exact Jacobian), the fold of cycles against railjax at tight tolerance.

The JAX forms are the library's own (tests/helpers.py, `rj.vehicles`); the NumPy/plain
arithmetic forms for scipy and AUTO-07p are written here and checked against the JAX forms
at random points (`check_forms`) on every run.
"""

from __future__ import annotations

import dataclasses
import pathlib
import sys
from collections.abc import Callable

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
if str(ROOT / "tests") not in sys.path:
    sys.path.insert(0, str(ROOT / "tests"))

import helpers  # noqa: E402  (tests/helpers.py: the exact oracles)

STIFF_RATE = helpers.STIFF_RATE


@dataclasses.dataclass
class Problem:
    name: str
    title: str
    n: int
    jax_field: Callable  # f(t, y, params)
    params: object  # PyTree
    lens: Callable
    y_eq: np.ndarray  # equilibrium at every p
    p_start: float  # equilibrium start
    p_eq_span: tuple  # span for the equilibrium run (contains the Hopf point)
    p_cyc_span: tuple  # span for the cycle branch
    rhs: Callable  # rhs(y, p) -> list, plain arithmetic (numpy floats or sympy symbols)
    exact: bool  # closed-form cycles?
    seed_p: float = 0.0  # where the peers that cannot switch at Hopf are seeded
    seed: Callable | None = None  # seed(p) -> (t (m,), y (m, n), period) on the stable cycle
    hopf_exact: float | None = None
    fold_exact: float | None = None
    ref: dict = dataclasses.field(default_factory=dict)  # reference values (w1)
    p_scale: float = 1.0


# -- the exact problems ---------------------------------------------------------------------


def _hopf_rhs(y, p):
    x, v = y[0], y[1]
    r2 = x * x + v * v
    g = p + 2.0 * r2 - r2 * r2
    w = 1.0 + 0.1 * r2
    return [g * x - w * v, g * v + w * x]


def _stiff_rhs(y, p):
    x, v, z = y[0], y[1], y[2]
    r2 = x * x + v * v
    g = p + 2.0 * z - r2 * r2
    w = 1.0 + 0.1 * r2
    return [g * x - w * v, g * v + w * x, -STIFF_RATE * (z - r2)]


def _circle_seed(stiff: bool):
    def seed(mu, m=101):
        c = helpers.subcritical_cycle(mu, "stable")
        t = np.linspace(0.0, c["period"], m)
        th = 2 * np.pi * t / c["period"]
        cols = [c["r"] * np.cos(th), c["r"] * np.sin(th)]
        if stiff:
            cols.append(np.full_like(t, c["r"] ** 2))
        return t, np.stack(cols, axis=1), c["period"]

    return seed


def exact_cycle(problem: Problem, p: float, amplitude: float) -> dict | None:
    """The exact cycle at `p` on the side of the fold that `amplitude` (= r) is on."""
    if not problem.exact or not (-1.0 < p < 0.0):
        return None
    branch = "unstable" if amplitude < 1.0 else "stable"
    if problem.name == "stiff":
        return helpers.stiff_cycle(p, branch)
    c = helpers.subcritical_cycle(p, branch)
    return c


def hopf_problem():
    return Problem(
        name="hopf", title="subcritical Hopf + fold of cycles (exact)", n=2,
        jax_field=helpers.hopf_cartesian, params=helpers.subcritical_params(-0.5),
        lens=lambda p: p["mu"], y_eq=np.zeros(2), p_start=-0.5, p_eq_span=(-0.5, 0.5),
        p_cyc_span=(-1.2, 0.0), rhs=_hopf_rhs, exact=True, seed_p=-0.5,
        seed=_circle_seed(False), hopf_exact=0.0, fold_exact=-1.0,
    )


def stiff_problem():
    return Problem(
        name="stiff", title="stiff variant, z' = -1000 (z - r^2) (exact)", n=3,
        jax_field=helpers.stiff_hopf_field, params=helpers.subcritical_params(-0.5),
        lens=lambda p: p["mu"], y_eq=np.zeros(3), p_start=-0.5, p_eq_span=(-0.5, 0.5),
        p_cyc_span=(-1.2, 0.0), rhs=_stiff_rhs, exact=True, seed_p=-0.5,
        seed=_circle_seed(True), hopf_exact=0.0, fold_exact=-1.0,
    )


# -- the wheelset ---------------------------------------------------------------------------


def wheelset_constants(model) -> dict:
    w = model.params.vehicle
    names = ("mass", "inertia_z", "half_gauge", "r0", "conicity", "k_y", "k_psi", "f11",
             "f22", "mu_n")
    c = {k: float(getattr(w, k)) for k in names}
    c["delta"] = float(w.flange.clearance)
    c["k0"] = float(w.flange.k)
    c["eps"] = float(w.flange.smoothing)
    return c


def make_wheelset_rhs(c: dict, minimum, maximum, sqrt):
    """`rhs(y, V)` of rjx-w1 in plain arithmetic (see railjax/vehicles/_wheelset.py).

    The Vermeulen-Johnson saturation `g(u) = 1 - u/3 + u^2/27` (u < 3), `1/u` (u >= 3) is
    written branch-free as `poly(min(u, 3)) + 1/max(u, 3) - 1/3`, so that AUTO-07p's
    transpiler (sympy Min/Max) accepts it; `minimum`, `maximum`, `sqrt` are numpy's or
    sympy's.
    """
    m, inertia, a, r0 = c["mass"], c["inertia_z"], c["half_gauge"], c["r0"]
    lam, ky, kpsi, f11, f22, mun = (c["conicity"], c["k_y"], c["k_psi"], c["f11"], c["f22"],
                                    c["mu_n"])
    delta, k0, eps = c["delta"], c["k0"], c["eps"]

    def relu(u):
        return 0.5 * (u + sqrt(u * u + eps * eps))

    def rhs(y, speed):
        q_y, q_psi, v_y, v_psi = y[0], y[1], y[2], y[3]
        xi = a * v_psi / speed + lam * q_y / r0
        eta = v_y / speed - q_psi
        x = f11 * xi / mun
        e = f22 * eta / mun
        u = sqrt(x * x + e * e)
        lo = minimum(u, 3.0)
        g = 1.0 - lo / 3.0 + lo * lo / 27.0 + 1.0 / maximum(u, 3.0) - 1.0 / 3.0
        f_xi, f_eta = mun * x * g, mun * e * g
        flange = k0 * (relu(q_y - delta) - relu(-q_y - delta))
        a_y = (-ky * q_y - flange - 2.0 * f_eta) / m
        a_psi = (-kpsi * q_psi - 2.0 * a * f_xi) / inertia
        return [v_y, v_psi, a_y, a_psi]

    return rhs


def w1_problem():
    import railjax.vehicles as rv  # `rj.vehicles` is not imported by `import railjax`

    model = rv.load("rjx-w1")
    c = wheelset_constants(model)
    rhs = make_wheelset_rhs(c, np.minimum, np.maximum, np.sqrt)
    return Problem(
        name="w1", title="rjx-w1 suspended wheelset (speed V, m/s)", n=4,
        jax_field=model.vector_field, params=model.params, lens=model.speed,
        y_eq=np.zeros(4), p_start=20.0, p_eq_span=(20.0, 150.0), p_cyc_span=(60.0, 100.0),
        rhs=rhs, exact=False, seed_p=None, seed=None, p_scale=10.0,
        ref={"constants": c},
    )


def all_problems():
    return [hopf_problem(), stiff_problem(), w1_problem()]


def check_forms(problem: Problem, seed: int = 0) -> float:
    """Max relative difference between `problem.rhs` and the JAX field at random states."""
    import equinox as eqx
    import jax.numpy as jnp

    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(20):
        if problem.name == "w1":
            y = rng.normal(size=4) * np.array([0.012, 4e-3, 0.3, 0.1])
            p = float(rng.uniform(30.0, 120.0))
        else:
            y = rng.normal(size=problem.n)
            p = float(rng.uniform(-1.2, 0.5))
        params = eqx.tree_at(problem.lens, problem.params, jnp.asarray(p))
        a = np.asarray(problem.jax_field(0.0, jnp.asarray(y), params))
        b = np.asarray(problem.rhs(y, p), dtype=float)
        worst = max(worst, float(np.max(np.abs(a - b) / (1e-300 + np.abs(a) + 1e-12 *
                                                         np.max(np.abs(a))))))
    return worst
