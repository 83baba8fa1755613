"""Errors of one tool's run on one problem, computed the same way for every tool."""

from __future__ import annotations

import numpy as np

from common import ToolRun, critical_at_fold, nontrivial
from problems import Problem, exact_cycle

FOLD_GAP = 1e-3  # points with |p - p_fold| < FOLD_GAP are ill-conditioned: left out


def _radius(y0):
    return float(np.hypot(y0[0], y0[1])) if y0 is not None else None


def evaluate(problem: Problem, run: ToolRun, ref: dict) -> dict:
    """`ref`: the reference values (exact, or for rjx-w1 the oracle and railjax tight)."""
    out = {"n_points": len(run.points), "failures": list(run.failures), "notes": list(run.notes)}
    out["hopf_p"] = run.hopf_p
    out["fold_p"] = run.fold_p
    if run.hopf_p is not None and ref.get("hopf_p") is not None:
        out["hopf_err"] = abs(run.hopf_p - ref["hopf_p"])
    if run.fold_p is not None and ref.get("fold_p") is not None:
        out["fold_err"] = abs(run.fold_p - ref["fold_p"])
    if run.fold_multiplier is not None:
        out["fold_mult_err"] = abs(run.fold_multiplier - 1.0)  # exact: a second 1
    if problem.exact:
        amp, per, lead, fast, used = [], [], [], [], 0
        for q in run.points:
            r = _radius(q.y0)
            if r is None or abs(q.p - ref["fold_p"]) < FOLD_GAP:
                continue
            ex = exact_cycle(problem, q.p, r)
            if ex is None:
                continue
            used += 1
            amp.append(abs(r - ex["r"]))
            per.append(abs(q.period - ex["period"]))
            m = nontrivial(q.multipliers)
            if m.size == 0:
                continue
            if problem.name == "stiff":
                # the slow (radial) multiplier and the fast one, exp(-1000 T) ~ 0
                slow = m[np.argmin(np.abs(np.abs(m) - ex["slow_multiplier"]))]
                lead.append(abs(slow - ex["slow_multiplier"]) / max(1.0, ex["slow_multiplier"]))
                fast.append(abs(np.min(np.abs(m)) - ex["fast_multiplier"]))
            else:
                lead.append(abs(m[0] - ex["multiplier"]) / max(1.0, ex["multiplier"]))
        out["points_checked"] = used
        out["amp_err"] = max(amp) if amp else None
        out["period_err"] = max(per) if per else None
        out["mult_err"] = max(lead) if lead else None
        if problem.name == "stiff":
            out["fast_mult_err"] = max(fast) if fast else None
        if run.fold_y0 is not None:
            out["fold_amp_err"] = abs(_radius(run.fold_y0) - 1.0)
        if run.fold_period is not None:
            out["fold_period_err"] = abs(run.fold_period - 2 * np.pi / 1.1)
    else:
        if run.fold_amplitude is not None and ref.get("fold_amplitude") is not None:
            out["fold_amp_err"] = abs(run.fold_amplitude - ref["fold_amplitude"])
        if run.fold_period is not None and ref.get("fold_period") is not None:
            out["fold_period_err"] = abs(run.fold_period - ref["fold_period"])
    return out


__all__ = ["evaluate", "critical_at_fold"]
