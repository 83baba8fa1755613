"""Folds of cycles located by the secant on the tangent's parameter component (`FoldSecant`),
against the exact fold of the subcritical Hopf normal form and the fold system (`FoldNewton`)."""

import diffrax as dfx
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import hopf_cartesian, subcritical_params

import railjax as rj
from railjax.periodic import _cycle_branch
from railjax.periodic._cycle_branch import FoldNewton, FoldSecant, fold_locator_for

# r' = r (mu + 2 r^2 - r^4), theta' = 1 + 0.1 r^2: the cycles r^2 = 1 -+ sqrt(1 + mu) meet
# in a fold at mu = -1, r = 1, period 2 pi / 1.1, where the nontrivial multiplier is 1.
FOLD_P, FOLD_R, FOLD_T = -1.0, 1.0, 2 * np.pi / 1.1


def mu_lens(p):
    return p["mu"]


def padded_field(t, y, params):
    """The subcritical normal form beside 20 decaying states: 22 states, the same cycles."""
    return jnp.concatenate([hopf_cartesian(t, y[:2], params), -y[2:]])


@pytest.fixture(scope="module")
def hopf():
    params = subcritical_params(-0.5)
    br = rj.continue_equilibria(hopf_cartesian, jnp.zeros(2), params, mu_lens,
                                p_span=(-0.5, 0.5), ds=0.07, ds_max=0.1)
    (h,) = br.hopf_points()
    return h, params


def _branch(hopf, fold_locator, checkpoint, **kw):
    h, params = hopf
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    return rj.continue_cycles(hopf_cartesian, h, params, mu_lens, p_span=(-1.2, -0.02),
                              flow=flow, max_steps=80, fold_locator=fold_locator,
                              checkpoint=checkpoint, **kw)


@pytest.fixture(scope="module")
def runs(hopf, tmp_path_factory):
    """The branch located both ways (the second run resumes the first one's checkpoint and
    recomputes no point, so both locators start from the same bracket), and what the
    locators saw: the problem, the algorithm and the raw branch."""
    seen = {}
    finalize = _cycle_branch._finalize

    def spy(problem, alg, raw, *args):
        seen.update(problem=problem, alg=alg, raw=raw, p_span=args[2], max_steps=args[3])
        return finalize(problem, alg, raw, *args)

    ckpt = tmp_path_factory.mktemp("fold_secant") / "branch.npz"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_cycle_branch, "_finalize", spy)
        (newton,) = _branch(hopf, "newton", ckpt).fold_points()
        (secant,) = _branch(hopf, "secant", ckpt).fold_points()
    return newton, secant, seen


def _check_exact(fold, tol_p=1e-8, tol_multiplier=1e-4):
    assert fold.converged and fold.result == rj.RESULTS.successful
    assert abs(fold.p - FOLD_P) <= tol_p
    assert fold.precision <= 1e-8
    assert abs(np.hypot(*fold.y0[:2]) - FOLD_R) < 1e-6
    assert abs(fold.period - FOLD_T) < 1e-6
    assert abs(fold.multiplier - 1.0) < tol_multiplier


def test_secant_against_exact_and_fold_system(runs):
    newton, secant, _ = runs
    _check_exact(newton)
    _check_exact(secant)
    assert abs(secant.p - newton.p) <= 1e-8
    assert abs(secant.period - newton.period) < 1e-6
    # The null vector: the state part of the tangent there, parallel to the fold system's v.
    cos = abs(np.dot(secant.null_vector, newton.null_vector)) / (
        np.linalg.norm(secant.null_vector) * np.linalg.norm(newton.null_vector))
    assert cos > 1 - 1e-8


def _secant_from(runs, widen):
    newton, _, seen = runs
    raw = seen["raw"]
    i, j = newton.index - widen, newton.index + 1 + widen
    assert raw.tests[i, 0] * raw.tests[j, 0] < 0
    out = _cycle_branch._fold_secant(
        seen["problem"], seen["alg"], (raw.u[i], raw.p[i], raw.tau[i]),
        (raw.u[j], raw.p[j], raw.tau[j]), raw.tests[i, 0], raw.tests[j, 0], seen["p_span"],
        seen["max_steps"], FoldSecant())
    return out, _distance(raw, i, j)


def _distance(raw, i, j):
    # The bracket's chord in (u, p): near a fold its p-width says little (both ends may have
    # nearly the same p, on either side of the turn).
    du = np.asarray(raw.u[j]) - np.asarray(raw.u[i])
    return float(np.hypot(np.linalg.norm(du), float(raw.p[j]) - float(raw.p[i])))


@pytest.mark.parametrize("widen", [1, 2])
def test_secant_from_a_wide_bracket(runs, widen):
    # A bracket `widen` points either side of the detected one (the same compiled step):
    # the fold deep inside it, a few more corrections, the same accuracy.
    (st, ok, precision, iterations), width = _secant_from(runs, widen)
    raw, i = runs[2]["raw"], runs[0].index
    assert ok and width > 1.5 * _distance(raw, i, i + 1)
    assert abs(float(st.p) - FOLD_P) <= 1e-8 and precision <= 1e-8
    assert abs(float(st.p) - runs[0].p) <= 1e-8
    # The state only to the accuracy of the zero of tau_p (tangents from the corrector's
    # last Jacobian), p to its square.
    assert abs(float(st.u[-1]) - FOLD_T) < 1e-5
    assert iterations <= 10


def test_secant_refuses_a_bracket_too_wide_for_its_chord(runs):
    # Across 8 points the chord leaves the branch: the first correction lands off the
    # bracket's piece of it (the equilibrium, or another cycle), which is refused rather
    # than iterated on, so the caller re-walks the bracket in shorter steps.
    (st, ok, _, _), _ = _secant_from(runs, 3)
    assert not ok or abs(float(st.p) - FOLD_P) <= 1e-8


def test_auto_selection():
    assert isinstance(fold_locator_for("auto", 66), FoldSecant)  # the coach
    assert isinstance(fold_locator_for("auto", 21), FoldSecant)
    assert isinstance(fold_locator_for("auto", 20), FoldNewton)
    assert isinstance(fold_locator_for("auto", 2), FoldNewton)
    assert isinstance(fold_locator_for("secant", 2), FoldSecant)
    assert isinstance(fold_locator_for("newton", 66), FoldNewton)
    mine = FoldSecant(max_iter=5, rtol=1e-9)
    assert fold_locator_for(mine, 2) is mine
    with pytest.raises(ValueError, match="fold_locator"):
        fold_locator_for("brent", 2)


def test_bad_fold_locator_raises_before_running(hopf):
    with pytest.raises(ValueError, match="fold_locator"):
        _branch(hopf, "bogus", None)


@pytest.mark.slow  # default-suite time (CI): run by `pytest -m slow`
def test_auto_takes_the_secant_on_a_large_problem(monkeypatch):
    # 22 states: "auto" must not build the fold system (nested forward mode).
    def refuse(*args, **kwargs):
        raise AssertionError("the fold system was used")

    monkeypatch.setattr(_cycle_branch, "_locate_fold_jit", refuse)
    params = subcritical_params(-0.5)
    y0 = jnp.zeros(22)
    br = rj.continue_equilibria(padded_field, y0, params, mu_lens, p_span=(-0.5, 0.5),
                                ds=0.07, ds_max=0.1, events=("hopf",))
    (h,) = br.hopf_points()
    flow = rj.Flow(dfx.Tsit5(), rtol=1e-10, atol=1e-12)
    # 45 steps: the last ones before the fold are short (the corrector's tolerance is 1e-8
    # above 20 states, and steps of 0.003-0.02 close to p = -1 are rejected).
    cb = rj.continue_cycles(padded_field, h, params, mu_lens, p_span=(-1.2, -0.02), flow=flow,
                            amplitude=0.5, max_steps=45, events=("fold",))
    (fold,) = cb.fold_points()
    # At the fold the critical multiplier and the trivial one form a Jordan block at 1, so
    # a monodromy error eps moves them by about sqrt(eps): above 20 states the monodromies
    # come from the Jacobian flow at rtol 1e-8, sqrt = 1e-4 (here 1.07e-4).
    _check_exact(fold, tol_multiplier=3 * np.sqrt(1e-8))
    assert np.max(np.abs(fold.y0[2:])) < 1e-8


@pytest.mark.slow
def test_coach_v_nlin_within_the_ramp_down_bracket():
    # The 66-state coach: "auto" locates its fold of cycles by the secant (the fold system's
    # nested forward mode ran for more than 25 minutes without finishing). Independent check:
    # a ramp-down simulation (benchmarks/diagrams.py --ramp, benchmarks/results/
    # diagrams_coach.json) still hunts at 65.42 m/s and has decayed at 63.42 m/s.
    cs = rj.critical_speeds(rj.vehicles.load("coach"), v_range=(20.0, 160.0))
    assert cs.result == rj.RESULTS.successful
    assert cs.diagnostics["cycles"]["fold_locator"] == "FoldSecant"
    assert abs(cs.v_lin - 98.416) < 0.01
    assert cs.hopf_type == "subcritical"
    assert cs.fold.converged and cs.fold.precision < 1e-6
    assert 63.4 <= cs.v_nlin <= 65.5
    assert abs(abs(cs.fold.multiplier) - 1.0) < 1e-3
