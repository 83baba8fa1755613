"""Saved results: branches, cycles, critical speeds and sweeps to and from `.npz` files.

One file holds everything: the arrays, stored exactly (`numpy.savez_compressed`, so a round
trip is bit-identical), and a JSON document under the key `__meta__` that describes the
object (its type, its scalar fields, which array is which) with a format version. Nothing is
pickled, so loading a file never runs code from it.

```python
rj.io.save(branch, "equilibria.npz")
branch = rj.io.load("equilibria.npz")
cycle = rj.io.load("cycle.npz", params=model.params)   # rebuild the parameter PyTree
```
"""

import dataclasses
import importlib
import importlib.metadata
import json
import pathlib
import types
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from ._misc import check_float64
from ._npz import write_npz
from ._results import RESULTS
from .continuation import Codim2Point, EquilibriumBranch, HopfCurve, SpecialPoint, SpecialPoints
from .critical import CriticalSpeeds, FoldGuess, HopfGuess, StabilityMap
from .periodic import (
    Collocation,
    Cycle,
    CycleBranch,
    CycleFoldCurve,
    CycleSpecialPoint,
    Flow,
    JacobianSparsity,
    PoincareSection,
)
from .sweeps import SweepResult

FORMAT_NAME = "railjax-results"
FORMAT_VERSION = 1
_META_KEY = "__meta__"


def _known_classes() -> dict:
    """The result types `save` writes and `load` rebuilds (a constant table, not a
    registry)."""
    classes = [EquilibriumBranch, SpecialPoints, SpecialPoint, Cycle, PoincareSection,
               CycleBranch, CycleSpecialPoint, CriticalSpeeds, HopfGuess, FoldGuess,
               SweepResult, HopfCurve, CycleFoldCurve, Codim2Point, StabilityMap, Collocation]
    return {c.__name__: c for c in classes}


# -- encoding --------------------------------------------------------------------------------


class _Writer:
    """Collects arrays under unique keys while the JSON description is built."""

    def __init__(self):
        self.arrays: dict[str, np.ndarray] = {}

    def array(self, value, key: str) -> dict:
        arr = np.asarray(value)
        if arr.dtype == object:
            raise TypeError(f"cannot save {key!r}: an object array (not numbers)")
        self.arrays[key] = arr
        return {"type": "array", "key": key, "jax": isinstance(value, jax.Array)}


def _is_array(value) -> bool:
    return isinstance(value, (np.ndarray, np.generic, jax.Array))


def _encode(value, key: str, out: _Writer, classes: dict):

    if value is None or isinstance(value, (bool, int, str)):
        return value
    if isinstance(value, float):
        return {"type": "float", "value": repr(value)}
    if isinstance(value, complex):
        return {"type": "complex", "real": repr(value.real), "imag": repr(value.imag)}
    if _is_array(value):
        return out.array(value, key)
    if isinstance(value, type(RESULTS.successful)):
        return {"type": "RESULTS", "name": _result_name(value)}
    if isinstance(value, Flow):
        return _encode_flow(value)
    if isinstance(value, JacobianSparsity):  # its pattern; the colouring is rebuilt from it
        return {"type": "JacobianSparsity", "pattern": out.array(value.pattern, key)}
    if isinstance(value, (types.FunctionType, types.BuiltinFunctionType)):
        return {"type": "function", "module": value.__module__, "name": value.__qualname__}
    if type(value).__name__ in classes and type(value) is classes[type(value).__name__]:
        fields = {f.name: _encode(getattr(value, f.name), f"{key}/{f.name}", out, classes)
                  for f in dataclasses.fields(value)}
        return {"type": "object", "class": type(value).__name__, "fields": fields}
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {"type": "dict",
                "items": {k: _encode(v, f"{key}/{k}", out, classes) for k, v in value.items()}}
    if isinstance(value, (list, tuple)):
        return {"type": "tuple" if isinstance(value, tuple) else "list",
                "items": [_encode(v, f"{key}/{i}", out, classes) for i, v in enumerate(value)]}
    leaves = jax.tree_util.tree_leaves(value)
    if len(leaves) == 1 and leaves[0] is value:  # not a PyTree node: nothing to store
        raise TypeError(f"railjax.io.save: cannot save {key} = {type(value).__name__!r} "
                        "(not an array, a number, a string or a PyTree of arrays)")
    return _encode_pytree(value, key, out)


def _result_name(result) -> str:

    for name in RESULTS._name_to_item:
        if bool(result == getattr(RESULTS, name)):
            return name
    raise TypeError(f"unknown RESULTS value {result!r}")  # pragma: no cover


def _encode_pytree(tree, key: str, out: _Writer) -> dict:
    """A PyTree of unknown type (model parameters): its array leaves by key path."""
    leaves, treedef = jax.tree_util.tree_flatten_with_path(tree)
    paths, skipped = [], []
    for path, leaf in leaves:
        name = jax.tree_util.keystr(path)
        if _is_array(leaf) or isinstance(leaf, (bool, int, float, complex)):
            out.array(leaf, f"{key}/{name}")
            paths.append(name)
        else:
            skipped.append(name)
    return {"type": "pytree", "key": key, "paths": paths, "skipped": skipped,
            "treedef": str(treedef)[:2000]}


def _encode_flow(flow) -> dict:
    ctrl = flow.stepsize_controller
    return {
        "type": "Flow",
        "solver": type(flow.solver).__name__,
        "rtol": flow.rtol,
        "atol": flow.atol,
        "pcoeff": flow.pcoeff,
        "icoeff": flow.icoeff,
        "max_steps": flow.max_steps,
        "dt0": flow.dt0,
        "adjoint": type(flow.adjoint).__name__,
        "stepsize_controller": None if ctrl is None else repr(ctrl)[:500],
    }


def save(obj, path) -> pathlib.Path:
    """Save a result to a `.npz` file.

    Saves `EquilibriumBranch`, `CycleBranch`, `Cycle`, `CriticalSpeeds` and sweep results,
    and dicts, lists or tuples of them. Arrays are stored exactly; the file is written to a
    temporary name and renamed, so an interrupted save never leaves a half-written file.

    **Arguments:**

    - `obj`: the result.
    - `path`: the file; `.npz` is appended if it has another suffix.

    **Returns:** the path written.

    **Raises:** `TypeError` for an object that is not a railjax result.

    !!! warning

        What is not an array is described, not stored: a `Cycle`'s vector field is saved by
        its import name, its `Flow` by solver name, tolerances and adjoint (a custom step-size
        controller or root finder is not kept), and model parameters by their array leaves.
        See `load` for how they come back.
    """
    path = pathlib.Path(path)
    if path.suffix != ".npz":
        path = path.with_name(path.name + ".npz")
    classes = _known_classes()
    if not (type(obj).__name__ in classes or isinstance(obj, (dict, list, tuple))):
        raise TypeError(
            f"railjax.io.save: cannot save a {type(obj).__name__}; expected one of "
            f"{', '.join(sorted(c for c in classes if c[0].isupper()))} (or a dict of them)"
        )
    out = _Writer()
    try:
        __version__ = importlib.metadata.version("railjax")
    except importlib.metadata.PackageNotFoundError:  # a source tree that was never installed
        __version__ = "unknown"

    meta = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "railjax": __version__,
            "object": _encode(obj, "obj", out, classes)}
    if _META_KEY in out.arrays:  # pragma: no cover - keys always start with "obj"
        raise TypeError("reserved key")
    return write_npz(path, {_META_KEY: np.array(json.dumps(meta)), **out.arrays},
                     compressed=True)


# -- decoding --------------------------------------------------------------------------------


class _Reader:
    def __init__(self, data, classes, params, vector_field):
        self.data = data
        self.classes = classes
        self.params = params
        self.vector_field = vector_field

    def array(self, node):
        arr = self.data[node["key"]]
        return jnp.asarray(arr) if node["jax"] else arr

    def decode(self, node):
        if node is None or isinstance(node, (bool, int, str)):
            return node
        kind = node["type"]
        if kind == "float":
            return float(node["value"])
        if kind == "complex":
            return complex(float(node["real"]), float(node["imag"]))
        if kind == "array":
            return self.array(node)
        if kind == "RESULTS":
            from ._results import RESULTS

            return getattr(RESULTS, node["name"])
        if kind == "Flow":
            return _decode_flow(node)
        if kind == "JacobianSparsity":
            return JacobianSparsity(np.asarray(self.array(node["pattern"]), dtype=bool))
        if kind == "function":
            return self.function(node)
        if kind == "pytree":
            return self.pytree(node)
        if kind == "dict":
            return {k: self.decode(v) for k, v in node["items"].items()}
        if kind in ("list", "tuple"):
            items = [self.decode(v) for v in node["items"]]
            return tuple(items) if kind == "tuple" else items
        if kind == "object":
            name = node["class"]
            if name not in self.classes:
                raise ValueError(
                    f"railjax.io.load: the file holds a {name}, which this version of railjax "
                    "does not know; upgrade railjax"
                )
            fields = {k: self.decode(v) for k, v in node["fields"].items()}
            try:
                return self.classes[name](**fields)
            except TypeError as e:
                raise ValueError(
                    f"railjax.io.load: the saved {name} does not fit this version of railjax "
                    f"({e}); it was probably written by another version"
                ) from e
        raise ValueError(f"railjax.io.load: unknown entry type {kind!r} in the file")

    def function(self, node):
        if self.vector_field is not None:
            return self.vector_field
        module, name = node["module"], node["name"]
        # Only railjax's own functions are imported by name: a file must not pick the code
        # that runs.
        if module.split(".")[0] != "railjax" or "<" in name:
            return None
        obj = importlib.import_module(module)
        for part in name.split("."):
            obj = getattr(obj, part)
        return obj

    def pytree(self, node):
        key = node["key"]
        leaves = {p: self.data[f"{key}/{p}"] for p in node["paths"]}
        if self.params is not None:
            return _fill_template(self.params, leaves)
        if all(p.startswith("['") and p.endswith("']") and p.count("[") == 1 for p in leaves):
            # A flat dict of arrays (the usual textbook parameters) rebuilds without help.
            return {p[2:-2]: jnp.asarray(v) for p, v in leaves.items()}
        warnings.warn(
            "railjax.io.load: the parameters are returned as a dict {key path: array}; pass "
            "params=<a PyTree of the same structure> (for example model.params) to rebuild "
            "them", stacklevel=3,
        )
        return {p: jnp.asarray(v) for p, v in leaves.items()}


def _fill_template(template, leaves: dict):
    paths, treedef = jax.tree_util.tree_flatten_with_path(template)
    names = [jax.tree_util.keystr(p) for p, leaf in paths if _is_array(leaf)
             or isinstance(leaf, (bool, int, float, complex))]
    if sorted(names) != sorted(leaves):
        missing = sorted(set(leaves) - set(names))[:3]
        extra = sorted(set(names) - set(leaves))[:3]
        raise ValueError(
            "railjax.io.load: params= does not match the saved parameters "
            f"(saved only: {missing}, template only: {extra})"
        )
    new = []
    for p, leaf in paths:
        name = jax.tree_util.keystr(p)
        if name in leaves:
            value = leaves[name]
            if np.shape(leaf) != value.shape:
                raise ValueError(f"railjax.io.load: params{name} has shape {np.shape(leaf)} "
                                 f"in the template but {value.shape} in the file")
            new.append(jnp.asarray(value) if isinstance(leaf, jax.Array) else value)
        else:
            new.append(leaf)
    return jax.tree_util.tree_unflatten(treedef, new)


def _decode_flow(node):
    import diffrax as dfx


    default = Flow()
    solver = default.solver
    if node["solver"] != type(solver).__name__:
        cls = getattr(dfx, node["solver"], None)
        try:
            solver = cls()
        except TypeError:
            warnings.warn(f"railjax.io.load: cannot rebuild the solver {node['solver']}; "
                          f"using {type(solver).__name__}", stacklevel=4)
    adjoint = default.adjoint
    if node["adjoint"] != type(adjoint).__name__:
        cls = getattr(dfx, node["adjoint"], None)
        if cls is not None:
            adjoint = cls()
    if node["stepsize_controller"] is not None:
        warnings.warn("railjax.io.load: the saved Flow had a custom step-size controller "
                      f"({node['stepsize_controller']}); using PIDController(rtol, atol)",
                      stacklevel=4)
    return Flow(solver=solver, rtol=node["rtol"], atol=node["atol"],
                pcoeff=node.get("pcoeff", 0.0), icoeff=node.get("icoeff", 1.0),
                max_steps=node["max_steps"], adjoint=adjoint, dt0=node["dt0"])


def read_metadata(path) -> dict:
    """The JSON description of a saved result (format, version, object tree), without
    loading the arrays into result objects."""
    with _open(path) as data:
        return _meta(data, path)


def _open(path):
    path = pathlib.Path(path)
    if not path.exists():
        raise FileNotFoundError(f"railjax.io.load: no such file: {path}")
    try:
        data = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ValueError(f"railjax.io.load: {path} is not a railjax results file ({e})") from e
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"railjax.io.load: {path} is not a railjax results file (a bare "
                         "array, not an .npz archive)")
    return data


def _meta(data, path) -> dict:
    if _META_KEY not in data.files:
        raise ValueError(f"railjax.io.load: {path} is not a railjax results file "
                         "(no metadata entry)")
    try:
        meta = json.loads(str(data[_META_KEY]))
    except ValueError as e:
        raise ValueError(f"railjax.io.load: {path} has unreadable metadata ({e})") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise ValueError(f"railjax.io.load: {path} is not a railjax results file")
    version = meta.get("version")
    if not isinstance(version, int) or version < 1:
        raise ValueError(f"railjax.io.load: {path} has an invalid format version {version!r}")
    if version > FORMAT_VERSION:
        raise ValueError(
            f"railjax.io.load: {path} was written in format version {version}, newer than "
            f"this railjax reads (up to {FORMAT_VERSION}); upgrade railjax "
            f"(the file says it was written by railjax {meta.get('railjax', '?')})"
        )
    return meta


def load(path, *, params=None, vector_field=None):
    """Load a result saved by `save`.

    **Arguments:**

    - `path`: the `.npz` file.
    - `params`: a PyTree of the saved parameters' structure (for example `model.params`),
        to rebuild a `Cycle`'s parameters. Without it, a flat dict of arrays comes back as
        that dict, and any other structure as `{key path: array}` (with a warning).
    - `vector_field`: the vector field of a saved `Cycle`. Without it, railjax's own
        functions (such as the vehicles' `vehicle_field`) are found by name; a user's
        function is not imported from a name in a file, and comes back as `None`.

    **Returns:** the object, with bit-identical arrays (JAX arrays where they were JAX
    arrays).

    **Raises:**

    - `FileNotFoundError` if there is no such file.
    - `ValueError` if the file is not a railjax results file, was written in a newer format
        version, or holds a type this version does not know.
    """
    check_float64("railjax.io.load")
    with _open(path) as data:
        meta = _meta(data, path)
        reader = _Reader(data, _known_classes(), params, vector_field)
        return reader.decode(meta["object"])
