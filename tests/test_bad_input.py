"""Bad input gives a clear error that names the problem, never a silent NaN branch.

One file for the whole public API, by subpackage: each case passes one mistake and matches
the message. Covered here: continue_equilibria, continue_cycles, find_cycle, PALC,
NewtonCountStepSize, Flow, PoincareSection, critical_speeds, sweep, tune, simulate,
vehicles.load, vehicles.ramp_down, io.load, stability.floquet_multipliers, contact.uic60,
contact.Profile.from_points, contact.contact_geometry, mechanics force elements,
vehicles.from_dict, vehicles.erri_b176_psd, io.save, use_kernel_store, the direct solves.
Elsewhere: the `railjax` command
(tests/test_cli.py), the kernel store (tests/test_kernels.py).
"""

import pathlib

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import (
    fold_field,
    hopf_cartesian,
    subcritical_cycle,
    subcritical_params,
    supercritical_params,
)

import railjax as rj


def lens(p):
    return p["mu"]


def kw():
    return dict(p_span=(-1.0, 1.0), max_steps=5)


# -- continue_equilibria ---------------------------------------------------------------------


def test_nan_y0():
    with pytest.raises(ValueError, match="y0"):
        rj.continue_equilibria(fold_field, jnp.array([jnp.nan]), {"mu": jnp.array(0.0)}, lens,
                               **kw())


def test_nan_param_named():
    with pytest.raises(ValueError, match=r"params\['k'\]"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]),
                               {"mu": jnp.array(0.0), "k": jnp.array(jnp.nan)}, lens, **kw())


def test_wrong_shape():
    with pytest.raises(ValueError, match="shape"):
        rj.continue_equilibria(lambda t, y, p: jnp.concatenate([y, y]), jnp.array([0.0]),
                               {"mu": jnp.array(0.0)}, lens, **kw())


def test_wrong_dtype():
    with pytest.raises(ValueError, match="dtype"):
        rj.continue_equilibria(lambda t, y, p: (y + p["mu"]).astype(jnp.float32),
                               jnp.array([0.0]), {"mu": jnp.array(0.0)}, lens, **kw())


def test_lens_not_scalar():
    with pytest.raises(ValueError, match="scalar"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]), {"mu": jnp.zeros(2)}, lens,
                               **kw())


def test_lens_not_a_leaf():
    with pytest.raises(ValueError, match="leaf"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]), {"mu": jnp.array(0.0)},
                               lambda p: p["mu"] * 2, **kw())


def test_no_equilibrium_near_start():
    with pytest.raises(ValueError, match="no equilibrium"):
        rj.continue_equilibria(lambda t, y, p: y * y + 1.0 + p["mu"], jnp.array([0.3]),
                               {"mu": jnp.array(0.0)}, lens, **kw())


def test_start_outside_span():
    with pytest.raises(ValueError, match="outside p_span"):
        rj.continue_equilibria(fold_field, jnp.array([0.0]), {"mu": jnp.array(2.0)}, lens,
                               **kw())


# -- find_cycle ------------------------------------------------------------------------------


SECTION = rj.PoincareSection(index=0, value=0.0, direction=1)
EXACT = subcritical_cycle(-0.5, "stable")
GUESS = jnp.array([0.0, -EXACT["r"] * 1.01])


def test_section_never_crossed():
    far = rj.PoincareSection(index=0, value=5.0, direction=1)  # the cycle has |x| <= 1.31
    with pytest.raises(ValueError, match="did not cross the section y\\[0\\] = 5.0"):
        rj.find_cycle(
            hopf_cartesian, jnp.array([0.8, 0.0]), subcritical_params(-0.5), section=far,
            transient=30.0, max_return_time=50.0,
        )
    with pytest.raises(ValueError, match="did not return"):
        rj.find_cycle(
            hopf_cartesian, jnp.array([0.0, -1.3]), subcritical_params(-0.5), section=far,
            max_return_time=50.0,
        )


def test_simulation_settles_to_equilibrium():
    # r0 = 0.3 is inside the unstable cycle (r = 0.54): the origin attracts it.
    with pytest.raises(ValueError, match="equilibrium"):
        rj.find_cycle(
            hopf_cartesian, jnp.array([0.3, 0.0]), subcritical_params(-0.5), section=SECTION,
            transient=80.0, max_return_time=50.0,
        )


def test_guess_converging_to_equilibrium():
    # Supercritical at mu = -0.5: no cycle, the origin (on the section) is a stable focus.
    with pytest.raises(ValueError, match="equilibrium"):
        rj.find_cycle(
            hopf_cartesian, jnp.array([0.0, -0.05]), supercritical_params(-0.5),
            section=SECTION, period_guess=6.0,
        )


def test_flow_max_steps_exceeded():
    with pytest.raises(RuntimeError, match="max_steps=8"):
        rj.find_cycle(
            hopf_cartesian, GUESS, subcritical_params(-0.5), section=SECTION,
            period_guess=EXACT["period"], flow=rj.Flow(max_steps=8), throw=True,
        )


def test_period_runs_away():
    # The true period is 10% above the guess, but T may grow by at most 5%.
    with pytest.raises(RuntimeError, match="period ran away"):
        rj.find_cycle(
            hopf_cartesian, GUESS, subcritical_params(-0.5), section=SECTION,
            period_guess=EXACT["period"] / 1.1, max_period_factor=1.05, throw=True,
        )


def test_newton_budget_exhausted():
    kwargs = dict(section=SECTION, period_guess=EXACT["period"], rtol=1e-17, atol=1e-17)
    with pytest.raises(RuntimeError, match="Newton did not converge"):
        rj.find_cycle(hopf_cartesian, GUESS * 1.1, subcritical_params(-0.5), throw=True,
                      **kwargs)
    # Without `throw` (the default of every driver) the failure is the result's code.
    cycle = rj.find_cycle(hopf_cartesian, GUESS * 1.1, subcritical_params(-0.5), **kwargs)
    assert cycle.result == rj.RESULTS.newton_failed
    assert np.all(np.isnan(np.asarray(cycle.amplitude)))


def test_bad_arguments():
    with pytest.raises(ValueError, match="out of range"):
        rj.find_cycle(
            hopf_cartesian, GUESS, subcritical_params(-0.5),
            section=rj.PoincareSection(index=2), period_guess=6.0,
        )
    with pytest.raises(ValueError, match="1-d"):
        rj.find_cycle(hopf_cartesian, GUESS[None], subcritical_params(-0.5), period_guess=6.0)
    with pytest.raises(ValueError, match="not finite"):
        rj.find_cycle(hopf_cartesian, GUESS * jnp.nan, subcritical_params(-0.5), period_guess=6.0)
    with pytest.raises(ValueError, match="positive"):
        rj.find_cycle(hopf_cartesian, GUESS, subcritical_params(-0.5), period_guess=-1.0)


# -- continuation strategies -----------------------------------------------------------------


def test_strategy_arguments():
    with pytest.raises(ValueError, match="u_scale and p_scale must be positive"):
        rj.PALC(u_scale=-1.0)
    with pytest.raises(ValueError, match="ds_min <= ds <= ds_max"):
        rj.NewtonCountStepSize(ds=1.0, ds_max=0.1)
    with pytest.raises(ValueError, match="rtol > 0 and atol > 0"):
        rj.Flow(rtol=-1.0)
    with pytest.raises(ValueError, match="pcoeff >= 0 and icoeff > 0"):
        rj.Flow(pcoeff=-0.3)
    with pytest.raises(ValueError, match="pcoeff >= 0 and icoeff > 0"):
        rj.Flow(icoeff=0.0)
    with pytest.raises(ValueError, match=r"direction must be \+1 or -1"):
        rj.PoincareSection(index=0, value=0.0, direction=3)


# -- continue_cycles -------------------------------------------------------------------------


def test_continue_cycles_bad_start():
    with pytest.raises(ValueError, match="must be a Cycle or a Hopf SpecialPoint"):
        rj.continue_cycles(hopf_cartesian, "x", subcritical_params(-0.5), lens, p_span=(-1, 1))


def test_continue_cycles_bad_span():
    with pytest.raises(ValueError, match="p_min < p_max"):
        rj.continue_cycles(hopf_cartesian, rj.Cycle, subcritical_params(-0.5), lens,
                           p_span=(1, -1))


# -- stability -------------------------------------------------------------------------------


def test_floquet_multipliers_not_square():
    # The annotation Float[Array, "n n"] rejects it first when the type-check hook is on.
    with pytest.raises((ValueError, TypeError), match="square|monodromy_matrix"):
        rj.stability.floquet_multipliers(jnp.ones((2, 3)))


# -- critical speeds, sweeps, tuning ---------------------------------------------------------


@pytest.fixture(scope="module")
def wheelset():
    return rj.vehicles.load("rjx-w1")


def test_critical_speeds_bad_range(wheelset):
    with pytest.raises(ValueError, match="positive speeds"):  # v = 0: the creepages are NaN
        rj.critical_speeds(wheelset, v_range=(0.0, 100.0))
    with pytest.raises(ValueError, match="v_lo < v_hi"):
        rj.critical_speeds(wheelset, v_range=(100.0, 10.0))
    with pytest.raises(ValueError, match="v_lo < v_hi"):
        rj.critical_speeds(wheelset, v_range=(float("nan"), 100.0))


def test_critical_speeds_bad_cycle_step(wheelset):
    for bad in (-1.0, 0.0, float("nan"), "big"):
        with pytest.raises(ValueError, match="cycle_ds_max"):
            rj.critical_speeds(wheelset, v_range=(10.0, 100.0), cycle_ds_max=bad)


def test_critical_speeds_unknown_state(wheelset):
    with pytest.raises(ValueError, match="unknown state 'nope'.*y_ws"):
        rj.critical_speeds(wheelset, v_range=(10.0, 100.0), state="nope")


def test_sweep_bad_values():
    params = {"mu": jnp.array(0.0)}
    with pytest.raises(ValueError, match="1 lenses but 2 value arrays"):
        rj.sweep(lens, params, [lens], [jnp.ones(2), jnp.ones(2)])
    with pytest.raises(ValueError, match="finite 1-d array"):
        rj.sweep(lens, params, lens, jnp.array([1.0, jnp.nan]))


def test_direct_solves_need_their_guess(wheelset):
    # Under the test suite's type-checking hook the annotation answers first; both name it.
    with pytest.raises(TypeError, match=r"(?s)guess.*HopfGuess"):
        rj.linear_critical_speed(wheelset, wheelset.params, None)
    with pytest.raises(TypeError, match=r"(?s)guess.*FoldGuess"):
        rj.nonlinear_critical_speed(wheelset, wheelset.params, None)


def test_tune_bad_bounds():
    model = rj.ODEModel(hopf_cartesian, subcritical_params(-0.5), lens, jnp.zeros(2))
    with pytest.raises(ValueError, match="lo < hi"):
        rj.tune(model, lambda m, p: 0.0, where=[lens], bounds=[(1.0, 0.0)])
    with pytest.raises(ValueError, match="outside the bounds"):
        rj.tune(model, lambda m, p: 0.0, where=[lens], bounds=[(1.0, 2.0)])


# -- vehicles --------------------------------------------------------------------------------


def test_load_bad_model_or_override():
    with pytest.raises(ValueError, match="Unknown vehicle 'nope'; available"):
        rj.vehicles.load("nope")
    with pytest.raises(ValueError, match="'no_such' matches no parameter"):
        rj.vehicles.load("rjx-w1", no_such=1.0)
    with pytest.raises(ValueError, match="k_y must be >= 0"):
        rj.vehicles.load("rjx-w1", k_y=-1.0)


def test_force_elements_and_parameter_files():
    with pytest.raises(ValueError, match="LinearSpring.k must be >= 0"):
        rj.mechanics.LinearSpring(k=-1.0)
    with pytest.raises(ValueError, match="BumpStop.clearance must be >= 0"):
        rj.mechanics.BumpStop(clearance=-1.0, k=1e6, smoothing=1e-4)
    with pytest.raises(ValueError, match="BumpStop.smoothing is not finite"):
        rj.mechanics.BumpStop(clearance=0.01, k=1e6, smoothing=float("nan"))
    with pytest.raises(ValueError, match=r"no \[vehicle\], \[operating\] table"):
        rj.vehicles.from_dict({"name": "x"})
    with pytest.raises(ValueError, match="non-negative spatial frequencies"):
        rj.vehicles.erri_b176_psd(np.array([-1.0, 1.0]))


def test_simulate_bad_state_or_span(wheelset):
    with pytest.raises(ValueError, match=r"y0 must have shape \(4,\)"):
        rj.simulate(wheelset, jnp.zeros(3), (0.0, 1.0))
    with pytest.raises(ValueError, match="t1 > t0"):
        rj.simulate(wheelset, wheelset.y0(), (1.0, 0.0))


def test_ramp_down_bad_speeds(wheelset):
    with pytest.raises(ValueError, match="v_start > v_stop > 0"):
        rj.vehicles.ramp_down(wheelset, 10.0, 50.0)


# -- contact ---------------------------------------------------------------------------------


def test_profiles():
    with pytest.raises(ValueError, match="inclination must be in"):
        rj.contact.uic60(-1.0)
    y = jnp.linspace(0.0, 0.01, 10)
    with pytest.raises(ValueError, match="at least 4 points"):
        rj.contact.Profile.from_points(y[:2], y[:2], kind="wheel")
    with pytest.raises(ValueError, match="'wheel' or 'rail'"):
        rj.contact.Profile.from_points(y, 0 * y, kind="axle")
    with pytest.raises(ValueError, match="must be finite"):
        rj.contact.Profile.from_points(y, y * jnp.nan, kind="wheel")


def test_contact_geometry_swapped_profiles():
    with pytest.raises(ValueError, match="got a rail profile where a wheel is needed"):
        rj.contact.contact_geometry(rj.contact.uic60(), rj.contact.s1002())


# -- io --------------------------------------------------------------------------------------


def test_io_save_refuses_opaque_objects(tmp_path):
    with pytest.raises(TypeError, match="cannot save obj/a = 'object'"):
        rj.io.save({"a": object()}, tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


def test_kernel_store_path_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ValueError, match="exists and is not a directory"):
        rj.use_kernel_store(f)


def test_io_load_missing_or_foreign(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        rj.io.load(tmp_path / "nope.npz")
    junk = pathlib.Path(tmp_path / "junk.npz")
    junk.write_text("not an archive")
    with pytest.raises(ValueError, match="not a railjax results file"):
        rj.io.load(junk)
