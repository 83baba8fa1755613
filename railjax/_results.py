"""Result codes of the drivers: failure is a value, with a message a user can act on."""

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
