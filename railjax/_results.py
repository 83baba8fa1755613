"""Result codes of the drivers: failure is a value, with a message a user can act on.

The convention, for every result railjax returns: results are `eqx.Module`s, and how a
computation ended is their `result: RESULTS` field (`RESULTS.successful` when it did what
was asked). Every host-side driver (`continue_equilibria`, `continue_cycles`, `find_cycle`,
`critical_speeds`, `tune`, `sweep`) takes `throw=`, default `False`: the result comes back
with its code and the caller decides; `throw=True` raises `RuntimeError` with the code's
message instead. Bad input (a wrong shape, a non-positive span, an unknown state) always
raises at once, `ValueError` naming the problem. Traced drivers (`*_scan`, the direct solves)
never raise: their failures are the code, or NaN with a `converged` flag, inside the result."""

import equinox as eqx


class RESULTS(eqx.Enumeration):
    """Why a continuation run, a shooting solve or a location stopped."""

    successful = ""
    reached_p_max = "The branch reached the upper bound of `p_span`."
    reached_p_min = "The branch reached the lower bound of `p_span`."
    max_steps_reached = "The run took `max_steps` continuation steps."
    min_step_reached = (
        "The step length fell below `ds_min` after repeated corrector failures; the branch "
        "may end at a singular point or the corrector tolerances may be too tight."
    )
    nonfinite = "The residual or its Jacobian became non-finite (NaN/inf)."
    early_stop = "A callback asked the run to stop."
    closed_loop = "The branch returned to its starting point (closed loop)."
    newton_failed = "Newton's method did not converge."
    not_located = "A special point was detected but its extended system did not converge."
    not_requested = (
        "A special point was detected between two branch points and not located (it is not "
        "in `locate`); its values are interpolated from the bracket."
    )
    no_hopf_point = (
        "No Hopf point in `v_range`: the stationary solution is stable throughout or unstable "
        "from the start."
    )
    no_fold = "The unstable cycle branch left `v_range` without a fold."
    cycles_failed = "The cycle branch ended abnormally (see `cycles.result`)."
    cycles_unfinished = (
        "The hunting branch stopped inside `v_range` (its step budget, a callback, or a noise "
        "floor while descending): it may fold below the lowest speed it reached, so the "
        "nonlinear critical speed is not known (raise `max_steps_cycles`; see "
        "`cycles.result` and `diagnostics['v_nlin_at_most']`)."
    )
    optimiser_failed = "The optimiser did not converge within `max_steps`."
    points_failed = "Some points failed (see `ok` and `errors`)."
    integration_failed = "An integration failed (max_steps of the Flow exceeded, or blow-up)."
    period_ran_away = "The period ran to a bound of its allowed interval."
    wrong_direction = "The orbit crosses the section against its `direction`."
    noise_floor = (
        "The corrector stalled where the shooting residual's integration noise exceeds the "
        "corrector's tolerance: the branch cannot be followed further with this flow (a "
        "tighter `flow` rtol lowers the noise, at more steps per period)."
    )


_STOPPED_OK = (
    RESULTS.successful,
    RESULTS.reached_p_max,
    RESULTS.reached_p_min,
    RESULTS.max_steps_reached,
    RESULTS.closed_loop,
    RESULTS.early_stop,
)


def is_normal_stop(result) -> bool:
    """True for the codes that end a branch normally (bounds, step budget, closed loop)."""
    return any(bool(result == r) for r in _STOPPED_OK)


def result_message(result) -> str:
    """The message of a `RESULTS` value (the name of the code if it has none)."""
    for name, item in RESULTS._name_to_item.items():
        if bool(result == item):
            return RESULTS[item] or name
    return str(result)  # pragma: no cover


def raise_if(throw: bool, result, what: str, ok=(RESULTS.successful,)) -> None:
    """`throw=True`: raise `RuntimeError` naming `what` and the message unless `result` is in
    `ok`."""
    if throw and not any(bool(result == r) for r in ok):
        raise RuntimeError(f"{what}: {result_message(result)}")
