"""railjax with `continue_cycles(method="collocation")`: the same pipeline as `tool_railjax`,
the cycles by Radau IIA collocation (16 intervals of degree 6) instead of shooting.

Collocation is railjax's path for small stiff problems; on the rjx-w1 wheelset (flange
contact, a kink in the orbit) a fixed uniform mesh is the wrong tool, so it is not run
there (`available_for`).
"""

from __future__ import annotations

import tool_railjax

NAME = "railjax (collocation)"
PROBLEMS = ("hopf", "stiff")


def available():
    return tool_railjax.available()


def pipeline(problem):
    return tool_railjax.pipeline(problem, method="collocation")


def postprocess(problem, out, extra):
    return tool_railjax.postprocess(problem, out, extra)
