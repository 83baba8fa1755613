"""Compiled kernels that outlive the process: a warm start for the next run of the same study.

A continuation run compiles a handful of programs (the PALC step, the start, the extended
systems). JAX's persistent compilation cache alone saves only the XLA part of that: every new
process still traces and lowers the diffrax solves in Python, which is most of the cost of a
small model. `use_kernel_store(directory)` keeps each program as a serialised `jax.export`
artefact keyed on everything that determines it, so a second process deserialises it
(milliseconds, no tracing) and its compilation is a persistent-cache hit.

The key hashes: the kernel's name; the shapes and dtypes of its array arguments; the static
part of its arguments (the pytree structure, solver and step-rule settings, tolerances, and
the *code* of the vector field and lens: bytecode, constants, closure values, defaults and the
user-module functions and values they reference, recursively); the versions of Python, jax,
jaxlib, equinox, diffrax, optimistix, lineax and NumPy; the source of railjax itself; and the
`EQX_ON_ERROR` setting. An edit to the model's code or a change of library therefore makes a
new kernel, never a stale one. What the key cannot see is a vector field that reads mutable
state outside its arguments at trace time (a global array changed in place, a file); pass
such data in `params`, or call `clear_kernel_store()`.

Programs that carry host callbacks cannot be exported. The callbacks in railjax's programs
are equinox runtime checks (e.g. lineax's in optimistix's implicit-function JVP, which the
forward sensitivities of an implicit solver go through), so kernels are traced for export
with those checks in equinox's `nan` mode: a check that fires yields NaN, which railjax's
finiteness checks turn into a failed step. A program that still has a callback (a user's own
`jax.debug.callback`, say) falls back to an ordinary `eqx.filter_jit` call, once per process,
with a warning naming it.
"""

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import os
import pathlib
import pickle
import platform
import sys
import types
import warnings

import equinox as eqx
import jax
import numpy as np

_STORE = {"dir": None}
_LIBRARIES = ("jax", "jaxlib", "numpy", "diffrax", "optimistix", "equinox", "lineax",
              "scipy", "builtins", "typing", "functools", "math", "jaxtyping", "railjax")


def use_kernel_store(directory=None) -> pathlib.Path:
    """Keep railjax's compiled kernels in `directory` for later processes.

    **Arguments:**

    - `directory`: where to keep them; default `$RAILJAX_KERNEL_STORE`, else
      `~/.cache/railjax/kernels`. `None` after a store was set switches back to that default.

    Also points JAX's persistent compilation cache at `directory/xla` (all programs, cached
    from the first compile on), since an exported kernel still has to be compiled once per
    process. Call it before the first continuation of the process.

    **Returns:** the directory.
    """
    if directory is None:
        directory = os.environ.get("RAILJAX_KERNEL_STORE") or (
            pathlib.Path.home() / ".cache" / "railjax" / "kernels")
    path = pathlib.Path(directory).expanduser().resolve()
    (path / "xla").mkdir(parents=True, exist_ok=True)
    if _STORE["dir"] is None:
        _STORE["previous"] = {k: getattr(jax.config, k) for k in _CACHE_OPTIONS}
    _set_cache({"jax_compilation_cache_dir": str(path / "xla"),
                "jax_persistent_cache_min_compile_time_secs": 0.0,
                "jax_persistent_cache_min_entry_size_bytes": 0})
    _STORE["dir"] = path
    for k in _KERNELS:
        k.loaded.clear()
    return path


def disable_kernel_store() -> None:
    """Stop using the kernel store in this process (the files stay) and give JAX's
    compilation-cache settings back the values they had before `use_kernel_store`."""
    if _STORE["dir"] is not None:
        _set_cache(_STORE.pop("previous", {}))
    _STORE["dir"] = None


_CACHE_OPTIONS = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
                  "jax_persistent_cache_min_entry_size_bytes")


def _set_cache(options):
    for k, v in options.items():
        jax.config.update(k, v)
    try:  # the cache is set up at the first compile; make a late call take effect too
        from jax._src import compilation_cache

        compilation_cache.reset_cache()
    except (ImportError, AttributeError):  # pragma: no cover - other jax versions
        pass


def clear_kernel_store() -> None:
    """Delete the stored kernels of the current store (not JAX's compilation cache)."""
    if _STORE["dir"] is None:
        return
    for f in pathlib.Path(_STORE["dir"]).glob("*.kernel"):
        f.unlink()
    for k in _KERNELS:
        k.loaded.clear()


# -- fingerprints ----------------------------------------------------------------------------


@functools.cache
def _environment() -> str:
    parts = [sys.version, platform.machine(), str(jax.config.jax_enable_x64),
             os.environ.get("EQX_ON_ERROR", "raise"), jax.default_backend()]
    for lib in ("jax", "jaxlib", "equinox", "diffrax", "optimistix", "lineax", "numpy"):
        try:
            parts.append(f"{lib}={importlib.metadata.version(lib)}")
        except importlib.metadata.PackageNotFoundError:  # pragma: no cover
            parts.append(f"{lib}=?")
    src = hashlib.sha256()
    root = pathlib.Path(__file__).resolve().parent
    for f in sorted(root.rglob("*.py")):
        src.update(str(f.relative_to(root)).encode())
        src.update(f.read_bytes())
    parts.append(src.hexdigest())
    return "\n".join(parts)


def _is_library(obj) -> bool:
    mod = getattr(obj, "__module__", None) or ""
    return mod.split(".")[0] in _LIBRARIES


class _Fingerprint:
    """A stable digest of static objects: code by content, never by memory address."""

    def __init__(self):
        self.h = hashlib.sha256()
        self.seen = set()

    def add(self, obj, depth=0):
        h = self.h
        if depth > 50:
            h.update(b"<deep>")
            return
        if obj is None or isinstance(obj, (bool, int, float, complex, str, bytes)):
            h.update(f"{type(obj).__name__}:{obj!r};".encode())
        elif isinstance(obj, (tuple, list)):
            h.update(f"{type(obj).__name__}[".encode())
            for x in obj:
                self.add(x, depth + 1)
            h.update(b"]")
        elif isinstance(obj, dict):
            h.update(b"{")
            for k in sorted(obj, key=repr):
                self.add(k, depth + 1)
                self.add(obj[k], depth + 1)
            h.update(b"}")
        elif isinstance(obj, (np.ndarray, np.generic)) or eqx.is_array(obj):
            a = np.asarray(obj)
            h.update(f"array{a.shape}{a.dtype};".encode())
            h.update(a.tobytes())
        elif isinstance(obj, types.CodeType):
            self._code(obj, depth)
        elif isinstance(obj, types.MethodType):
            self.add(obj.__func__, depth + 1)
            self.add(obj.__self__, depth + 1)
        elif isinstance(obj, functools.partial):
            h.update(b"partial")
            self.add(obj.func, depth + 1)
            self.add(obj.args, depth + 1)
            self.add(obj.keywords, depth + 1)
        elif isinstance(obj, types.FunctionType):
            self._function(obj, depth)
        elif isinstance(obj, types.ModuleType):
            h.update(f"module:{obj.__name__};".encode())
        elif isinstance(obj, type):
            h.update(f"type:{obj.__module__}.{obj.__qualname__};".encode())
        elif isinstance(obj, jax.tree_util.PyTreeDef):
            self._treedef(obj, depth)
        elif dataclasses.is_dataclass(obj) or hasattr(obj, "__dict__") or _slots(obj):
            h.update(f"obj:{type(obj).__module__}.{type(obj).__qualname__}(".encode())
            if id(obj) in self.seen:
                h.update(b"<cycle>)")
                return
            self.seen.add(id(obj))
            if dataclasses.is_dataclass(obj):
                fields = {f.name: getattr(obj, f.name, None) for f in dataclasses.fields(obj)}
            elif hasattr(obj, "__dict__"):
                fields = dict(vars(obj))
            else:
                fields = {k: getattr(obj, k, None) for k in _slots(obj)}
            self.add(fields, depth + 1)
            h.update(b")")
        else:
            # A repr that holds a memory address makes a key of this process only: such a
            # kernel is correct but never reused.
            h.update(f"{type(obj).__qualname__}:{obj!r};".encode())

    def _treedef(self, td, depth):
        data = td.node_data()
        if data is None:
            self.h.update(b"*")
            return
        node_type, aux = data
        self.add(node_type, depth + 1)
        self.add(aux, depth + 1)
        self.h.update(b"(")
        for child in td.children():
            self._treedef(child, depth + 1)
        self.h.update(b")")

    def _function(self, fn, depth):
        self.h.update(f"fn:{fn.__module__}.{fn.__qualname__};".encode())
        if _is_library(fn) or id(fn) in self.seen:
            return  # library code is covered by the versions and railjax's source hash
        self.seen.add(id(fn))
        self._code(fn.__code__, depth)
        self.add(fn.__defaults__, depth + 1)
        self.add(fn.__kwdefaults__, depth + 1)
        for cell in fn.__closure__ or ():
            try:
                self.add(cell.cell_contents, depth + 1)
            except ValueError:  # an empty cell
                self.h.update(b"<empty>")
        # Module-level names the code reads: helper functions, constants, arrays.
        g = fn.__globals__
        for name in _global_names(fn.__code__):
            if name in g:
                self.add(name, depth + 1)
                self.add(g[name], depth + 1)

    def _code(self, code, depth):
        h = self.h
        h.update(code.co_code)
        h.update(repr(code.co_names).encode())
        h.update(repr(code.co_varnames).encode())
        for c in code.co_consts:
            if isinstance(c, types.CodeType):
                self._code(c, depth + 1)
            else:
                h.update(repr(c).encode())

    def digest(self) -> str:
        return self.h.hexdigest()[:32]


def _slots(obj):
    names = []
    for cls in type(obj).__mro__:
        slots = cls.__dict__.get("__slots__", ())
        names.extend([slots] if isinstance(slots, str) else slots)
    return [n for n in names if n not in ("__dict__", "__weakref__")]


def _global_names(code):
    names = set(code.co_names)
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            names |= _global_names(c)
    return sorted(names)


def _missing():
    from equinox._module._flatten import MISSING

    return MISSING


class _Pickler(pickle.Pickler):
    # Output treedefs of equinox modules hold equinox's `MISSING` sentinel, which must come
    # back as the singleton (equality is identity), not as a fresh instance.
    def reducer_override(self, obj):
        if type(obj).__name__ == "_Missing" and obj is _missing():
            return _missing, ()
        return NotImplemented


def _dumps(obj) -> bytes:
    import io

    buf = io.BytesIO()
    _Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buf.getvalue()


# -- kernels ---------------------------------------------------------------------------------


_KERNELS = []


class Kernel:
    """`eqx.filter_jit(fn)`, stored and reloaded through `jax.export` when a store is in use."""

    def __init__(self, fn, name=None):
        self.fn = fn
        self.name = name or fn.__name__
        self.jitted = eqx.filter_jit(fn)
        self.loaded = {}
        self.keys = {}
        self.unexportable = set()
        functools.update_wrapper(self, fn)
        _KERNELS.append(self)

    def _key(self, static, in_tree, leaves) -> str:
        fp = _Fingerprint()
        fp.add(self.name)
        fp.add(_environment())
        fp.add(jax.tree_util.tree_structure(static))
        fp.add(jax.tree_util.tree_leaves(static))
        fp.add(in_tree)
        fp.add([(x.shape, str(x.dtype), bool(getattr(x, "weak_type", False))) for x in leaves])
        return fp.digest()

    def _cached_key(self, static, in_tree, leaves) -> str:
        # Fingerprinting walks the model's code and closure arrays (~2 ms for a contact-table
        # bogie): once per configuration, not once per continuation step. The memo is keyed
        # on the static objects' identities and holds them, so an id is never reused while
        # its entry lives (the same rule as `jax.jit`'s cache on static arguments).
        static_leaves, static_tree = jax.tree_util.tree_flatten(static)
        avals = tuple((x.shape, str(x.dtype), bool(getattr(x, "weak_type", False)))
                      for x in leaves)
        try:
            memo = (static_tree, tuple(map(id, static_leaves)), in_tree, avals)
            hit = self.keys.get(memo)
        except TypeError:  # an unhashable static node: no memo
            return self._key(static, in_tree, leaves)
        if hit is None:
            if len(self.keys) > 256:
                self.keys.clear()
            hit = (self._key(static, in_tree, leaves), static_leaves)
            self.keys[memo] = hit
        return hit[0]

    def __call__(self, *args, **kwargs):
        if _STORE["dir"] is None:
            return self.jitted(*args, **kwargs)
        dyn, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, in_tree = jax.tree_util.tree_flatten(dyn)
        key = self._cached_key(static, in_tree, leaves)
        if key in self.unexportable:
            return self.jitted(*args, **kwargs)
        entry = self.loaded.get(key)
        if entry is None:
            entry = self._load_or_export(key, static, in_tree, leaves)
            if entry is None:
                return self.jitted(*args, **kwargs)
            self.loaded[key] = entry
        call, out_tree = entry
        return jax.tree_util.tree_unflatten(out_tree, call(*leaves))

    def _load_or_export(self, key, static, in_tree, leaves):
        path = pathlib.Path(_STORE["dir"]) / f"{self.name}-{key}.kernel"
        if path.exists():
            try:
                blob, out_tree = pickle.loads(path.read_bytes())
                exported = jax.export.deserialize(bytearray(blob))
                return jax.jit(exported.call), out_tree
            except Exception as e:  # a truncated or foreign file: rebuild it
                warnings.warn(f"railjax: ignoring unreadable kernel {path.name}: {e}",
                              stacklevel=3)
        out_tree_box = []

        def flat(*lv):
            a, kw = eqx.combine(jax.tree_util.tree_unflatten(in_tree, lv), static)
            out = self.fn(*a, **kw)
            out_leaves, out_tree = jax.tree_util.tree_flatten(out)
            out_tree_box.append(out_tree)
            return out_leaves

        try:
            with _checks_as_nan():
                exported = jax.export.export(jax.jit(flat))(*leaves)
            blob = _dumps((exported.serialize(), out_tree_box[0]))
        except (NotImplementedError, TypeError, ValueError, ImportError,
                pickle.PicklingError) as e:
            self.unexportable.add(key)
            warnings.warn(f"railjax: kernel {self.name!r} cannot be stored ({e}); it is "
                          "compiled in every process", stacklevel=3)
            return None
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_bytes(blob)
        os.replace(tmp, path)  # atomic: concurrent processes never read half a file
        return jax.jit(exported.call), out_tree_box[0]


@contextlib.contextmanager
def _checks_as_nan():
    """Trace with equinox's runtime checks in `nan` mode (no host callbacks, so the program
    can be exported). Safe for railjax's kernels: every result they return is checked for
    finiteness (a failed step, a non-converged extended system), so a check that fires
    turns into a flagged failure, never a silent number. The setting is restored at once;
    programs traced outside the store keep raising."""
    try:
        from equinox import _errors
    except ImportError:  # pragma: no cover - other equinox versions
        yield
        return
    old = getattr(_errors, "EQX_ON_ERROR", None)
    _errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        _errors.EQX_ON_ERROR = old


def kernel(fn=None, *, name=None):
    """Decorator: a `Kernel` (a `filter_jit` that the kernel store can keep)."""
    if fn is None:
        return functools.partial(kernel, name=name)
    return Kernel(fn, name)
