"""Continuation of limit cycles: branch switching at Hopf, folds of cycles, PD and NS points."""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    hopf_cartesian,
    roessler_field,
    roessler_params,
    stiff_cycle,
    stiff_hopf_field,
    subcritical_cycle,
    subcritical_params,
    supercritical_cycle,
    supercritical_params,
)

import railjax as rj


def mu_lens(p):
    return p["mu"]


def nontrivial(mult):
    mult = np.asarray(mult)
    k = np.argmin(np.abs(mult - 1))
    return np.delete(mult, k)


def _hopf(field, y0, params):
    br = rj.continue_equilibria(field, y0, params, mu_lens, p_span=(-0.5, 0.5), ds=0.07,
                                ds_max=0.1)
    (h,) = br.hopf_points()
    return h


def check_subcritical_branch(cb, multipliers=True):
    """Every point against the exact cycle of its branch (r^2 < 1 unstable, > 1 stable)."""
    r = np.asarray(cb.amplitude[:, 0])
    for k, mu in enumerate(np.asarray(cb.p)):
        branch = "unstable" if r[k] < 1 else "stable"
        exact = subcritical_cycle(mu, branch)
        assert abs(r[k] - exact["r"]) < 1e-6, (k, mu)
        assert abs(float(cb.period[k]) - exact["period"]) < 1e-7
        lead = nontrivial(cb.multipliers[k])
        lead = lead[np.argmax(np.abs(lead))]
        if multipliers and abs(mu + 1) > 1e-3:  # away from the fold: well conditioned
            assert abs(lead - exact["multiplier"]) < 1e-5 * max(1.0, exact["multiplier"])
            assert bool(cb.stable[k]) == (branch == "stable")


def test_subcritical_from_hopf_through_fold():
    params = subcritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    assert h.lyapunov > 0
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cb = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                            flow=flow, max_steps=80)
    assert cb.result == rj.RESULTS.reached_p_max
    check_subcritical_branch(cb)
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p + 1.0) < 1e-8
    # Fold of cycles: r = 1, the nontrivial multiplier passes 1.
    assert abs(np.hypot(*fold.y0[:2]) - 1.0) < 1e-6
    # Both sides were visited: unstable cycles first, then stable ones.
    assert not np.any(np.asarray(cb.stable[: fold.index]))
    assert np.all(np.asarray(cb.stable[fold.index + 2:]))
    # The trivial multiplier: within 1e-6 of 1 at every point.
    assert np.all(np.min(np.abs(np.asarray(cb.multipliers) - 1), axis=1) < 1e-6)


def test_locate_only_what_is_asked():
    # The fold at mu = -1 exactly: detected either way; located only when asked.
    params = subcritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    runs = {locate: rj.continue_cycles(hopf_cartesian, h, params, mu_lens,
                                       p_span=(-1.2, -0.02), flow=flow, max_steps=80,
                                       locate=locate)
            for locate in ((), "lowest_fold")}
    (bracketed,) = runs[()].fold_points()
    assert bracketed.result == rj.RESULTS.not_requested and not bracketed.converged
    i = bracketed.index
    r = np.asarray(runs[()].amplitude[:, 0])
    # The bracket holds the exact fold (r = 1: unstable cycles r < 1 on one side).
    assert (r[i] - 1.0) * (r[i + 1] - 1.0) < 0
    assert abs(bracketed.p + 1.0) <= max(abs(float(runs[()].p[j]) + 1.0) for j in (i, i + 1))
    (fold,) = runs["lowest_fold"].fold_points()
    assert fold.converged and fold.result == rj.RESULTS.successful
    assert abs(fold.p + 1.0) < 1e-8
    with pytest.raises(ValueError, match="locate"):
        rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                           flow=flow, locate="folds")


def test_stiff_variant_fast_multiplier():
    params = subcritical_params(-0.5)
    h = _hopf(stiff_hopf_field, jnp.zeros(3), params)
    assert abs(h.p) < 1e-10 and h.lyapunov > 0
    flow = rj.Flow(rtol=1e-10, atol=1e-12)  # Kvaerno5 with the working root finder
    cb = rj.continue_cycles(stiff_hopf_field, h, params, mu_lens, p_span=(-1.2, -0.02),
                            flow=flow, max_steps=80)
    check_subcritical_branch(cb, multipliers=False)  # the slow multiplier is checked below
    (fold,) = cb.fold_points()
    assert abs(fold.p + 1.0) < 1e-8
    r = np.asarray(cb.amplitude[:, 0])
    for k, mu in enumerate(np.asarray(cb.p)):
        exact = stiff_cycle(mu, "unstable" if r[k] < 1 else "stable")
        m = np.sort(np.abs(nontrivial(cb.multipliers[k])))
        assert m[0] < 1e-6  # exact: exp(-1000 T) ~ 0, not the ~0.06 of collocation codes
        if abs(mu + 1) > 1e-3:
            assert bool(cb.stable[k]) == (r[k] > 1)
            assert abs(m[1] - exact["slow_multiplier"]) < 1e-5 * max(1, exact["slow_multiplier"])


def test_supercritical_from_hopf():
    params = supercritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    assert h.lyapunov < 0
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cb = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-0.5, 0.6),
                            flow=flow, max_steps=40)
    assert cb.result == rj.RESULTS.reached_p_max and np.all(np.asarray(cb.p) > 0)
    for k, mu in enumerate(np.asarray(cb.p)):
        exact = supercritical_cycle(mu)
        assert abs(float(cb.amplitude[k, 0]) - exact["r"]) < 1e-6
        assert abs(float(cb.period[k]) - exact["period"]) < 1e-7
        lead = nontrivial(cb.multipliers[k])[0]
        assert abs(lead - exact["multiplier"]) < 1e-6
    assert np.all(np.asarray(cb.stable))
    assert cb.fold_points() == []


def two_oscillators(t, y, params):
    """A unit Stuart-Landau cycle (omega 1) driving nothing, beside a focus z2 with growth mu.

    On the cycle z2 = 0, so the multipliers are 1, exp(-2 T) and exp((mu +- i w2) T) with
    T = 2 pi: a Neimark-Sacker point at mu = 0 exactly.
    """
    x1, y1, x2, y2 = y[0], y[1], y[2], y[3]
    r1 = x1 * x1 + y1 * y1
    r2 = x2 * x2 + y2 * y2
    g1 = 1.0 - r1
    g2 = params["mu"] - r2
    w2 = params["w2"]
    return jnp.stack([g1 * x1 - y1, g1 * y1 + x1, g2 * x2 - w2 * y2, g2 * y2 + w2 * x2])


@pytest.mark.parametrize("fold_locator", ["newton", "secant"])
def test_neimark_sacker_detection(fold_locator):
    # "newton" (the default below 20 states) locates the torus point by cycles at fixed mu,
    # "secant" (the default above) by corrector steps along the branch.
    params = {"mu": jnp.array(-0.2), "w2": jnp.array(np.sqrt(2.0))}
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cyc = rj.find_cycle(two_oscillators, jnp.array([1.0, 0.0, 0.0, 0.0]), params,
                        section=rj.PoincareSection(index=1), period_guess=2 * np.pi, flow=flow)
    cb = rj.continue_cycles(two_oscillators, cyc, params, mu_lens, p_span=(-0.2, 0.2),
                            flow=flow, max_steps=30, p_scale=0.05, fold_locator=fold_locator)
    ns = [s for s in cb.special_points if s.kind == "neimark_sacker"]
    assert len(ns) == 1 and ns[0].converged
    assert abs(ns[0].p) < 1e-9
    # The critical pair at the torus bifurcation: exp(+-i w2 T), on the unit circle.
    assert abs(abs(ns[0].multiplier) - 1) < 1e-8
    assert abs(abs(np.angle(ns[0].multiplier)) - (np.sqrt(2) * 2 * np.pi) % (2 * np.pi)) < 1e-6
    assert not any(s.kind == "period_doubling" for s in cb.special_points)


@pytest.mark.slow
def test_roessler_period_doubling():
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    params = roessler_params(2.5)
    cyc = rj.find_cycle(roessler_field, jnp.array([1.0, 1.0, 0.0]), params, transient=200.0,
                        section=rj.PoincareSection(index=0, value=0.0, direction=-1),
                        flow=flow)
    cb = rj.continue_cycles(roessler_field, cyc, params, lambda p: p["c"], p_span=(2.5, 3.2),
                            flow=flow, max_steps=40, p_scale=0.1)
    pd = [s for s in cb.special_points if s.kind == "period_doubling"]
    assert len(pd) == 1
    # First period doubling of the Roessler system with a = b = 0.2 near c = 2.83.
    assert abs(pd[0].p - 2.832) < 0.01
    assert abs(pd[0].multiplier + 1) < 1e-6


@pytest.mark.parametrize("fold_locator", ["secant", "newton"])
def test_loose_jacobian_flow_keeps_points_and_fold(fold_locator):
    # Jacobians (monodromies) at rtol 1e-6, residuals at 1e-10: the points are the exact
    # cycles to the residual's accuracy, and the fold, an extremum of p along the branch,
    # moves by the square of the tangent's error only.
    params = subcritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    loose = rj.Flow(dfx.Tsit5(), rtol=1e-6, atol=1e-8)
    cb = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                            flow=flow, jacobian_flow=loose, fold_locator=fold_locator,
                            max_steps=80)
    assert cb.result == rj.RESULTS.reached_p_max
    check_subcritical_branch(cb, multipliers=False)
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p + 1.0) < 1e-8
    # The multipliers carry the loose flow's error (the exact one: subcritical_cycle).
    r = np.asarray(cb.amplitude[:, 0])
    for k, mu in enumerate(np.asarray(cb.p)):
        if abs(mu + 1) > 1e-3:
            exact = subcritical_cycle(mu, "unstable" if r[k] < 1 else "stable")
            lead = nontrivial(cb.multipliers[k])
            lead = lead[np.argmax(np.abs(lead))]
            assert abs(lead - exact["multiplier"]) < 1e-3 * max(1.0, exact["multiplier"])


@pytest.mark.parametrize("fold_locator", ["secant", "newton"])
def test_frozen_grid_keeps_exact_points_and_fold(fold_locator):
    # Every corrector solve on the step grid of its predicted point: the points are the
    # exact cycles to the flow's accuracy, the fold is at mu = -1, and each point's
    # residual on its own frozen grid is at round-off (Newton converged quadratically).
    params = subcritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    cb = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                            flow=flow, frozen_grid=True, fold_locator=fold_locator,
                            max_steps=80)
    assert cb.result == rj.RESULTS.reached_p_max
    check_subcritical_branch(cb)
    (fold,) = cb.fold_points()
    assert fold.converged and abs(fold.p + 1.0) < 1e-8
    problem = rj.CycleProblem(hopf_cartesian, params, mu_lens, cb.section, flow,
                              frozen_grid=True)
    k = len(cb.p) // 2
    u = jnp.concatenate([cb.y0[k], cb.period[k][None]])
    p = jnp.asarray(cb.p[k])
    frozen = problem.freeze(u, p)
    assert frozen.grid is not None and problem.grid is None
    assert float(jnp.max(jnp.abs(frozen.residual(u, p)))) < 1e-12
    with pytest.raises(ValueError, match="frozen_grid"):
        rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                           flow=flow, frozen_grid="yes")


def test_jacobian_flow_argument_is_checked():
    params = subcritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    with pytest.raises(ValueError, match="jacobian_flow"):
        rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                           jacobian_flow="loose")


def test_a_shooting_step_onto_the_equilibrium_is_not_admissible():
    # The shooting residual vanishes at the equilibrium (the origin, on the section v = 0)
    # for any period: a corrector may converge there. `CycleProblem.admissible` refuses a
    # point whose field speed fell below 1 % of the previous point's in one step, and
    # accepts the next cycle of the branch (r of the exact stable cycles at mu = -0.5, -0.6).
    from railjax.periodic import CycleProblem, PoincareSection

    params = subcritical_params(-0.5)
    problem = CycleProblem(hopf_cartesian, params, mu_lens,
                           PoincareSection(index=1, value=0.0, direction=1))
    a, b = subcritical_cycle(-0.5, "stable"), subcritical_cycle(-0.6, "stable")
    u_a = jnp.asarray([a["r"], 0.0, a["period"]])
    u_b = jnp.asarray([b["r"], 0.0, b["period"]])
    u_eq = jnp.asarray([0.0, 0.0, a["period"]])
    p_a, p_b = jnp.asarray(-0.5), jnp.asarray(-0.6)
    assert bool(problem.admissible(u_b, p_b, u_a, p_a))
    assert not bool(problem.admissible(u_eq, p_b, u_a, p_a))
    # The equilibrium does solve the shooting residual: the test is what keeps it out.
    assert float(jnp.max(jnp.abs(problem.residual(u_eq, p_b)))) < 1e-12


@pytest.mark.parametrize("thread", [True, False])
def test_amplitudes_beside_the_run_or_in_it(thread, tmp_path, monkeypatch):
    # The amplitudes integrated on the second thread belong to their own points (each
    # against its exact cycle), also for a run resumed from a checkpoint, whose first
    # points come from the file with no amplitude job behind them: those, and only those,
    # are integrated after the run.
    import threading

    from railjax.periodic import _cycle_branch

    calls = {"beside": 0, "after": 0}
    amplitude_of = _cycle_branch._amplitude_of

    def counted(*args):
        beside = threading.current_thread().name.startswith("railjax-amplitude")
        calls["beside" if beside else "after"] += 1
        return amplitude_of(*args)

    monkeypatch.setattr(_cycle_branch, "_amplitude_of", counted)
    params = subcritical_params(-0.5)
    h = _hopf(hopf_cartesian, jnp.zeros(2), params)
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    path = tmp_path / "run.npz"
    kw = dict(p_span=(-1.2, -0.02), flow=flow, amplitude_thread=thread, locate=())
    first = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, max_steps=80,
                               checkpoint=path, callback=lambda st: int(st.num_steps) >= 10,
                               **kw)
    k0 = int(first.num_points)
    assert k0 >= 10 and calls == {"beside": k0 if thread else 0, "after": 0}
    cb = rj.continue_cycles(hopf_cartesian, h, params, mu_lens, max_steps=80,
                            checkpoint=path, **kw)
    k = int(cb.num_points)
    assert k > k0
    assert calls == ({"beside": k, "after": k0} if thread else {"beside": 0, "after": 0})
    np.testing.assert_array_equal(np.asarray(cb.p[: int(first.num_points)]),
                                  np.asarray(first.p))
    check_subcritical_branch(cb)
    with pytest.raises(ValueError, match="amplitude_thread"):
        rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                           amplitude_thread="yes")
