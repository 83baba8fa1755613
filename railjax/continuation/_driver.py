"""The two drivers around one compiled PALC step.

`run_continuation` is a Python loop (progress, callbacks, early stop, Ctrl-C keeps the points so
far); `run_continuation_scan` runs the same step inside `lax.while_loop` so that `jax.vmap` over a
parameter gives a batch of whole branches. Both return a `RawBranch` with buffers of length
`max_steps + 1`, NaN-padded past `num_points`, so everything downstream compiles once per
`max_steps`, whatever length the branch turns out to have.
"""

import sys
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from .._custom_types import Array, Float, Int, PyTree
from .._kernels import kernel
from .._npz import write_npz
from .._results import RESULTS
from ._palc import PALC, ContinuationState
from ._problem import AbstractContinuationProblem


class RawBranch(eqx.Module):
    """The points of a branch as the drivers record them (NaN past `num_points`)."""

    u: Float[Array, "N m"]
    p: Float[Array, " N"]
    tau: Float[Array, "N m+1"]
    observed: PyTree
    tests: Float[Array, "N 2"]
    num_newton: Int[Array, " N"]
    ds: Float[Array, " N"]
    num_points: Int[Array, ""]
    num_steps: Int[Array, ""]
    result: RESULTS


def _record(state: ContinuationState):
    return (state.u, state.p, state.tau, state.observed, state.tests, state.num_newton, state.ds)


def _empty_buffers(state: ContinuationState, size: int, xp=jnp):
    """NaN (or -1) buffers for `size` points; `xp=np` builds them on the host, where eager
    `jnp.full` would compile one small program per leaf shape."""

    def buf(x):
        x = xp.asarray(x)
        fill = xp.nan if xp.issubdtype(x.dtype, xp.inexact) else -1
        return xp.full((size,) + x.shape, fill, dtype=x.dtype)

    return jax.tree_util.tree_map(buf, _record(state))


def _write(buffers, index, state):
    # Out-of-range indices are dropped, which is how a rejected step writes nothing.
    return jax.tree_util.tree_map(
        lambda b, x: b.at[index].set(x, mode="drop"), buffers, _record(state)
    )


def _raw(buffers, num_points, num_steps, result) -> RawBranch:
    u, p, tau, observed, tests, num_newton, ds = buffers
    return RawBranch(u, p, tau, observed, tests, num_newton, ds, num_points, num_steps, result)


@kernel
def _start(problem, alg: PALC, u0, p0, direction, tangent):
    return alg.start(problem, u0, p0, direction, tangent)


@kernel
def _step(problem, alg: PALC, state, p_span, max_steps: int):
    return alg.step(problem, state, p_span, max_steps)


class _ProgressLine:
    """The progress display without tqdm: at most one line a second on standard error,
    `continuation: 37 points, p=85.2, ds=0.31` (rewritten in place on a terminal)."""

    def __init__(self, desc="continuation", interval=1.0):
        self.desc, self.interval = desc, interval
        self.n, self.postfix, self.last = 0, {}, time.perf_counter()
        self.tty = sys.stderr.isatty()
        self.shown = False

    def _line(self):
        extra = ", ".join(f"{k}={v}" for k, v in self.postfix.items())
        return f"{self.desc}: {self.n} points" + (f", {extra}" if extra else "")

    def _show(self):
        sys.stderr.write(("\r" if self.tty else "") + self._line() + ("" if self.tty else "\n"))
        sys.stderr.flush()
        self.shown = True

    def update(self, k=1):
        self.n += k

    def set_postfix(self, **kw):
        self.postfix = kw
        now = time.perf_counter()
        if now - self.last >= self.interval:
            self.last = now
            self._show()

    def close(self):
        if self.n:
            self._show()
        if self.tty and self.shown:
            sys.stderr.write("\n")
            sys.stderr.flush()


def _progress_printer(enabled):
    if not enabled:
        return None
    try:
        from tqdm.auto import tqdm

        return tqdm(desc="continuation", unit="pt", leave=False)
    except ImportError:  # tqdm is optional
        return _ProgressLine()


def run_continuation(
    problem: AbstractContinuationProblem,
    alg: PALC,
    u0: ArrayLike,
    p0: ArrayLike,
    *,
    p_span: ArrayLike,
    max_steps: int = 200,
    direction: int = 1,
    callback: Callable | None = None,
    progress: bool = False,
    tangent: ArrayLike | None = None,
    checkpoint=None,
) -> RawBranch:
    """Follow a branch with a Python loop around one compiled step.

    **Arguments:**

    - `problem`, `alg`: the continuation problem and algorithm (`PALC`).
    - `u0`, `p0`: a point near the branch; `u0` is corrected at fixed `p0` first.
    - `p_span`: `(p_min, p_max)`; the run stops at the first point outside.
    - `max_steps`: the number of attempted steps (accepted or not).
    - `direction`: `+1` starts towards increasing `p`, `-1` towards decreasing `p`.
    - `callback`: `callback(state) -> bool | None`, called after every step with the
      `ContinuationState`; returning `True` stops the run (`RESULTS.early_stop`).
    - `progress`: show a progress bar (tqdm, if installed) on standard error.
    - `tangent`: start on the hyperplane orthogonal to this direction in `(u, p)` instead of
      at fixed `p0` (see `PALC.init`), e.g. along the amplitude at a Hopf point.
    - `checkpoint`: a path. After every accepted point the points so far and the state are
      written there (npz); if the file exists when the run starts, the run resumes from it
      and recomputes nothing. Delete the file to start afresh.

    **Returns:** a `RawBranch`. Interrupting with Ctrl-C returns what was computed so far,
    with `RESULTS.early_stop`.
    """
    dtype = jnp.asarray(u0).dtype
    p_span = jnp.asarray(p_span, dtype=dtype)
    # The first `_step` corrects the start: one compiled program for the whole run.
    state = _start(problem, alg, u0, p0, np.asarray(direction, dtype=dtype), tangent)
    size = max_steps + 1
    records = []
    if checkpoint is not None:
        state, records = _resume(checkpoint, state, records)
    result = state.result
    bar = _progress_printer(progress)
    try:
        while not bool(state.done):
            state = _step(problem, alg, state, p_span, max_steps)
            if bool(state.accepted):
                records.append(jax.tree_util.tree_map(np.asarray, _record(state)))
                if checkpoint is not None:
                    _save_checkpoint(checkpoint, state, records)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(p=f"{float(state.p):.6g}", ds=f"{float(state.ds):.3g}")
            result = state.result
            if callback is not None and callback(state):
                result = RESULTS.early_stop
                break
    except KeyboardInterrupt:
        print(
            f"continuation interrupted after {len(records)} points; returning them",
            file=sys.stderr,
        )
        result = RESULTS.early_stop
    finally:
        if bar is not None:
            bar.close()
    num_points = len(records)
    template = _empty_buffers(state, size, xp=np)
    if num_points:
        stacked = jax.tree_util.tree_map(lambda *xs: np.stack(xs), *records)
        buffers = jax.tree_util.tree_map(
            lambda b, s: np.concatenate([s, b[num_points:]], axis=0), template, stacked
        )
    else:
        buffers = template
    buffers = jax.tree_util.tree_map(jnp.asarray, buffers)
    return _raw(buffers, jnp.asarray(num_points), state.num_steps, result)


def run_continuation_scan(
    problem: AbstractContinuationProblem,
    alg: PALC,
    u0: ArrayLike,
    p0: ArrayLike,
    *,
    p_span: ArrayLike,
    max_steps: int = 200,
    direction: int = 1,
) -> RawBranch:
    """The traced driver: the same step in `lax.while_loop`, NaN-padded buffers.

    Safe under `jax.jit` and `jax.vmap` (for example over a parameter inside `problem`).
    """
    dtype = jnp.asarray(u0).dtype
    p_span = jnp.asarray(p_span, dtype=dtype)
    state = alg.start(problem, u0, p0, jnp.asarray(direction, dtype=dtype))
    buffers = _empty_buffers(state, max_steps + 1)
    n0 = jnp.zeros((), jnp.int32)

    def cond(carry):
        state, _, _ = carry
        return ~state.done

    def body(carry):
        state, buffers, n = carry
        state = alg.step(problem, state, p_span, max_steps)
        buffers = _write(buffers, jnp.where(state.accepted, n, max_steps + 1), state)
        return state, buffers, n + jnp.where(state.accepted, 1, 0)

    state, buffers, n = jax.lax.while_loop(cond, body, (state, buffers, n0))
    return _raw(buffers, n, state.num_steps, state.result)


_CHECKPOINT_FORMAT = 5  # 3: ContinuationState.num_residual; 4: kappa, num_coarse; 5: far_ratio


def _save_checkpoint(path, state: ContinuationState, records) -> None:
    leaves = jax.tree_util.tree_leaves(state)
    rec_leaves = [jax.tree_util.tree_leaves(r) for r in records]
    arrays = {f"s{i}": np.asarray(x) for i, x in enumerate(leaves)}
    for k, rl in enumerate(zip(*rec_leaves)):
        arrays[f"r{k}"] = np.stack(rl)
    # Atomic: a run killed mid-write leaves the previous checkpoint.
    write_npz(path, {"format": np.asarray(_CHECKPOINT_FORMAT),
                     "num_records": np.asarray(len(records)), **arrays})


def _resume(path, state: ContinuationState, records):
    import os

    if not os.path.exists(path):
        return state, records
    with np.load(path, allow_pickle=False) as data:
        if int(data["format"]) != _CHECKPOINT_FORMAT:
            raise ValueError(f"checkpoint {path} has format {int(data['format'])}, "
                             f"this railjax writes {_CHECKPOINT_FORMAT}")
        leaves, treedef = jax.tree_util.tree_flatten(state)
        new = []
        for i, x in enumerate(leaves):
            y = data[f"s{i}"]
            if y.shape != np.shape(x):
                raise ValueError(f"checkpoint {path} does not match this problem "
                                 f"(state leaf {i}: {y.shape} vs {np.shape(x)})")
            new.append(jnp.asarray(y, dtype=jnp.asarray(x).dtype))
        state = jax.tree_util.tree_unflatten(treedef, new)
        rec_def = jax.tree_util.tree_structure(_record(state))
        n = int(data["num_records"])
        cols = [data[f"r{k}"] for k in range(rec_def.num_leaves)]
        records = [jax.tree_util.tree_unflatten(rec_def, [c[j] for c in cols])
                   for j in range(n)]
    return state, records
