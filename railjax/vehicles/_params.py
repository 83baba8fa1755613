"""Parameter PyTrees shared by every vehicle: `Operating`, `Params`, and validation."""

import dataclasses

import equinox as eqx
import jax
import numpy as np

from .._custom_types import Array, Float
from .._misc import as_param, is_tracer
from ._track import AbstractTrack, IdealTrack


class Operating(eqx.Module):
    """Operating conditions.

    **Arguments:**

    - `speed`: forward speed `V`, m/s; must be positive (creepages divide by it).
    """

    speed: Float[Array, ""] = eqx.field(converter=as_param)  # m/s

    _positive = ("speed",)


class Params(eqx.Module):
    """Everything a vehicle vector field depends on, as one PyTree of float64 arrays.

    Any leaf can be the continuation parameter, swept with `jax.vmap` or differentiated:
    `eqx.tree_at(lambda p: p.operating.speed, params, 60.0)` or
    `eqx.tree_at(lambda p: p.vehicle.primary.k_y, params, 2e6)`.

    **Arguments:**

    - `vehicle`: the vehicle's parameters (a `SuspendedWheelset`, `CooperriderBogie`,
        `Coach`, ...); it also selects the equations of motion.
    - `operating`: [`Operating`][] conditions.
    - `track`: the track input, [`IdealTrack`][] (autonomous field) or
        [`IrregularTrack`][].
    """

    vehicle: eqx.Module
    operating: Operating
    track: AbstractTrack = IdealTrack()


def vehicle_field(t, y, params: Params):
    """The vector field `dy/dt = f(t, y, params)` of any railjax vehicle (diffrax form).

    Dispatches on the type of `params.vehicle`; the function object itself never changes,
    so it can be a static field of a continuation problem or a `Flow` call without
    retracing.
    """
    return params.vehicle.vector_field(t, y, params.operating, params.track)


def _rule(module, attr):
    names = ()
    for cls in type(module).__mro__:
        names = names + tuple(cls.__dict__.get(attr, ()))
    return names


def validate(tree, name: str = "params") -> None:
    """Check a concrete parameter PyTree; raise `ValueError` naming the offending field.

    Every floating leaf must be finite. Each module may declare class attributes
    `_positive` and `_nonnegative` (field names); those leaves must be `> 0` or `>= 0`.
    Traced leaves (under `jit`/`vmap`) are skipped, so the check costs nothing inside
    compiled code.

    **Raises:**

    `ValueError` with the dotted path, e.g. `params.vehicle.wheelset.mass must be > 0`.
    """

    def walk(node, path):
        if isinstance(node, eqx.Module):
            pos, nonneg = _rule(node, "_positive"), _rule(node, "_nonnegative")
            for f in dataclasses.fields(node):
                value = getattr(node, f.name, None)
                sub = f"{path}.{f.name}"
                if isinstance(value, (eqx.Module, tuple, list, dict)):
                    walk(value, sub)
                    continue
                if not isinstance(value, (jax.Array, np.ndarray, float, int)):
                    continue
                if is_tracer(value):
                    continue
                arr = np.asarray(value)
                if not np.issubdtype(arr.dtype, np.number):
                    continue
                if not np.all(np.isfinite(arr)):
                    raise ValueError(f"{sub} is not finite: {arr}.")
                if f.name in pos and not np.all(arr > 0):
                    raise ValueError(f"{sub} must be > 0, got {arr}.")
                if f.name in nonneg and not np.all(arr >= 0):
                    raise ValueError(f"{sub} must be >= 0, got {arr}.")
        elif isinstance(node, (tuple, list)):
            for i, v in enumerate(node):
                walk(v, f"{path}[{i}]")
        elif isinstance(node, dict):
            for k, v in node.items():
                walk(v, f"{path}.{k}")

    walk(tree, name)
