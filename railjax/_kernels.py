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

A stored file holds data only, and nothing in it is executed when it is read: the program as
`jax.export`'s own serialisation (StableHLO and its shapes, a flatbuffer), the structure of
the kernel's output as JSON, and an HMAC-SHA256 tag under a per-user key. The output
structure is rebuilt from a whitelist: tuples, lists, dicts and `None`; classes of railjax,
equinox, jax, diffrax, optimistix and lineax named by module and qualified name (looked up
in modules already imported, never imported); and, for anything else (a user's parameter
Module, the vector field held in a static field), a position in the caller's own arguments,
which the key guarantees have the same structure. A file that is not authenticated, is
truncated or fails to decode is skipped with one warning and compiled afresh.

Programs that carry host callbacks cannot be exported. The callbacks in railjax's programs
are equinox runtime checks (e.g. lineax's in optimistix's implicit-function JVP, which the
forward sensitivities of an implicit solver go through), so kernels are traced for export
with those checks in equinox's `nan` mode: a check that fires yields NaN, which railjax's
finiteness checks turn into a failed step. A program that still has a callback (a user's own
`jax.debug.callback`, say) falls back to an ordinary `eqx.filter_jit` call, once per process,
with a warning naming it. The private JAX and equinox APIs the store needs are in
`railjax._compat`; on versions other than those it was tested with, the store is off.
"""

import collections
import contextlib
import dataclasses
import functools
import hashlib
import hmac
import importlib.metadata
import json
import os
import pathlib
import platform
import secrets
import struct
import sys
import types
import warnings

import equinox as eqx
import jax
import numpy as np

from . import _compat

_STORE = {"dir": None}
_LIBRARIES = ("jax", "jaxlib", "numpy", "diffrax", "optimistix", "equinox", "lineax",
              "scipy", "builtins", "typing", "functools", "math", "jaxtyping", "railjax")
_WARNED = set()


def _warn_once(message: str, stacklevel: int = 2) -> None:
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, stacklevel=stacklevel + 1)


def use_kernel_store(directory=None) -> pathlib.Path | None:
    """Keep railjax's compiled kernels in `directory` for later processes.

    **Arguments:**

    - `directory`: where to keep them; default `$RAILJAX_KERNEL_STORE`, else
      `~/.cache/railjax/kernels`. `None` after a store was set switches back to that default.

    Also points JAX's persistent compilation cache at `directory/xla` (all programs, cached
    from the first compile on), since an exported kernel still has to be compiled once per
    process. Call it before the first continuation of the process. This changes three of
    `jax.config`'s options (`jax_compilation_cache_dir`,
    `jax_persistent_cache_min_compile_time_secs`, `jax_persistent_cache_min_entry_size_bytes`);
    `disable_kernel_store()` gives them back their previous values.

    **Security model.** Reading the store never executes code from it. A kernel file is
    data (a `jax.export` serialisation, a JSON description of the output structure) and
    carries an HMAC-SHA256 tag under a key private to the user: `$RAILJAX_KERNEL_KEY`, else
    `~/.config/railjax/kernel-store.key`, 32 random bytes created on first use with mode 0600
    and refused if group or others can read it. A file without a valid tag (written by
    someone else, copied from another machine, truncated, edited) is skipped with one warning
    and recompiled. The compiled executables in `directory/xla` are JAX's own cache, which
    railjax does not authenticate: the store is therefore refused (one warning, kernels are
    compiled by plain `jit`) unless `directory` and `directory/xla` belong to the user and
    neither group nor others can write to them. Do not point the store at a directory
    someone else filled, and do not copy another user's store into yours: an XLA cache
    entry is machine code.

    **Returns:** the directory, or `None` if the store was refused (see above, or the
    installed jax/equinox are not versions the store was tested with).
    """
    reason = _compat.unsupported()
    if reason is not None:
        _warn_once(f"railjax: no kernel store: {reason}; kernels are compiled in every "
                   "process")
        disable_kernel_store()
        return None
    if directory is None:
        directory = os.environ.get("RAILJAX_KERNEL_STORE") or (
            pathlib.Path.home() / ".cache" / "railjax" / "kernels")
    path = pathlib.Path(directory).expanduser().resolve()
    if path.exists() and not path.is_dir():
        raise ValueError(f"use_kernel_store: {path} exists and is not a directory; pass a "
                         "directory for the kernel store (it is created if missing)")
    path.mkdir(mode=0o700, parents=True, exist_ok=True)
    (path / "xla").mkdir(mode=0o700, exist_ok=True)
    try:
        for d in (path, path / "xla"):
            _check_private(d, "directory")
        key = _user_key()
    except _Refused as e:
        _warn_once(f"railjax: no kernel store: {e}; kernels are compiled in every process")
        disable_kernel_store()
        return None
    if _STORE["dir"] is None:
        _STORE["previous"] = {k: getattr(jax.config, k) for k in _CACHE_OPTIONS}
    _set_cache({"jax_compilation_cache_dir": str(path / "xla"),
                "jax_persistent_cache_min_compile_time_secs": 0.0,
                "jax_persistent_cache_min_entry_size_bytes": 0})
    _STORE["dir"] = path
    _STORE["key"] = key
    for k in _KERNELS:
        k.loaded.clear()
    return path


def disable_kernel_store() -> None:
    """Stop using the kernel store in this process (the files stay) and give JAX's
    compilation-cache settings back the values they had before `use_kernel_store`."""
    if _STORE["dir"] is not None:
        _set_cache(_STORE.pop("previous", {}))
    _STORE["dir"] = None
    _STORE.pop("key", None)


_CACHE_OPTIONS = ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs",
                  "jax_persistent_cache_min_entry_size_bytes")


def _set_cache(options):
    for k, v in options.items():
        jax.config.update(k, v)
    # The cache is set up at the first compile; make a late call take effect too.
    with contextlib.suppress(_compat.Unsupported):
        _compat.reset_compilation_cache()


def clear_kernel_store() -> None:
    """Delete the stored kernels of the current store (not JAX's compilation cache)."""
    if _STORE["dir"] is None:
        return
    for f in pathlib.Path(_STORE["dir"]).glob("*.kernel"):
        f.unlink()
    for k in _KERNELS:
        k.loaded.clear()


# -- the user's key and the store's permissions ----------------------------------------------


class _Refused(Exception):
    """The store or its key is not private to the user."""


def _key_path() -> pathlib.Path:
    env = os.environ.get("RAILJAX_KERNEL_KEY")
    if env:
        return pathlib.Path(env).expanduser()
    config = os.environ.get("XDG_CONFIG_HOME") or pathlib.Path.home() / ".config"
    return pathlib.Path(config).expanduser() / "railjax" / "kernel-store.key"


def _check_private(path, what, mode_mask=0o022, fd=None):
    """Refuse `path` unless it belongs to this user and `mode_mask` bits are clear."""
    if not hasattr(os, "getuid"):  # pragma: no cover - no POSIX permissions (Windows)
        return
    st = os.stat(path if fd is None else fd)
    if st.st_uid != os.getuid():
        raise _Refused(f"the {what} {path} belongs to another user")
    if st.st_mode & mode_mask:
        who = "group or others can write to" if mode_mask == 0o022 else \
            "group or others can read or write"
        fix = "chmod go-w" if mode_mask == 0o022 else "chmod 600"
        raise _Refused(f"{who} the {what} {path} ({fix} it)")


def _user_key() -> bytes:
    """The user's HMAC key: read it, or create it (mode 0600) on first use."""
    path = _key_path()
    nofollow = getattr(os, "O_NOFOLLOW", 0)
    if not path.exists():
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | nofollow, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(secrets.token_bytes(32))
        try:
            os.link(tmp, path)  # never replaces a key another process created meanwhile
        except FileExistsError:
            pass
        except OSError:  # pragma: no cover - a file system without hard links
            os.replace(tmp, path)
        finally:
            tmp.unlink(missing_ok=True)
    try:
        fd = os.open(path, os.O_RDONLY | nofollow)
    except OSError as e:
        raise _Refused(f"cannot read the key file {path} ({e})") from e
    with os.fdopen(fd, "rb") as f:
        _check_private(path, "key file", mode_mask=0o077, fd=f.fileno())
        key = f.read()
    if len(key) < 32:
        raise _Refused(f"the key file {path} holds fewer than 32 bytes (delete it to make a "
                       "new one)")
    return key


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


# -- stored files: data only, authenticated ----------------------------------------------------
#
# A file is MAGIC | tag (32 bytes) | len(header), len(program) (2 x 8 bytes, big-endian) |
# header (JSON) | program (jax.export's serialisation). The tag is HMAC-SHA256 under the
# user's key over MAGIC, the file's name and everything after the tag, so a valid file moved
# to another kernel's name fails too.

_MAGIC = b"railjax kernel v2\n"
_TAG = 32


class _Bad(Exception):
    """A stored file that is not one of this user's kernels, or cannot be decoded."""


class _Unstorable(Exception):
    """A kernel whose output structure cannot be written as data."""


def _mac(key, name, body):
    return hmac.new(key, _MAGIC + name.encode() + b"\0" + body, hashlib.sha256).digest()


def _seal(key, name, header: bytes, program: bytes) -> bytes:
    body = struct.pack(">QQ", len(header), len(program)) + header + program
    return _MAGIC + _mac(key, name, body) + body


def _unseal(key, name, data: bytes):
    """(header, program) of an authenticated file; `_Bad` says what is wrong with it."""
    if not data.startswith(_MAGIC):
        raise _Bad("it is not a railjax kernel file of this version")
    body = data[len(_MAGIC) + _TAG:]
    if len(body) < 16:
        raise _Bad("it is truncated")
    n_header, n_program = struct.unpack(">QQ", body[:16])
    if len(body) < 16 + n_header + n_program:
        raise _Bad("it is truncated")
    if len(body) > 16 + n_header + n_program:
        raise _Bad("it has trailing bytes")
    if not hmac.compare_digest(data[len(_MAGIC):len(_MAGIC) + _TAG], _mac(key, name, body)):
        raise _Bad("it is not authenticated by this user's key (written by someone else, or "
                   "altered)")
    return body[16:16 + n_header], body[16 + n_header:]


# -- output structures as data ---------------------------------------------------------------

_PACKAGES = frozenset({"railjax", "equinox", "jax", "jaxlib", "diffrax", "optimistix",
                       "lineax"})
_BUILTINS = {"tuple": tuple, "list": list, "dict": dict, "None": type(None),
             "OrderedDict": collections.OrderedDict}
_BUILTIN_NAMES = {v: k for k, v in _BUILTINS.items()}


def _named_class(module: str, qualname: str) -> type:
    """A class of an allowed package, looked up in an already imported module."""
    if module.split(".")[0] not in _PACKAGES:
        raise _Bad(f"class {module}.{qualname} is not in an allowed package")
    obj = sys.modules.get(module)
    if obj is None:
        raise _Bad(f"module {module} is not imported")
    for part in qualname.split("."):
        if not part.isidentifier():
            raise _Bad(f"class {module}.{qualname} cannot be named")
        obj = getattr(obj, part, None)
    if not isinstance(obj, type) or obj.__module__ != module or obj.__qualname__ != qualname:
        raise _Bad(f"{module}.{qualname} is not a class")
    return obj


def _class_name(cls):
    """(module, qualname) if `cls` can be named (and found again), else None."""
    module, qualname = getattr(cls, "__module__", ""), getattr(cls, "__qualname__", "")
    if not isinstance(module, str) or not isinstance(qualname, str):
        return None
    try:
        return (module, qualname) if _named_class(module, qualname) is cls else None
    except _Bad:
        return None


class _Refs:
    """The objects of the caller's arguments that a stored structure may name by position:
    the node types, the auxiliary data of every node, and the non-array leaves, in
    traversal order. Two calls under one key have arguments of the same structure, hence
    the same positions."""

    def __init__(self, tree):
        self.types, self.values = [], []
        leaves, treedef = jax.tree_util.tree_flatten(tree)
        self._walk(treedef)
        self.values.extend(x for x in leaves if not eqx.is_array(x))
        self.type_index, self.value_index = {}, {}
        for i, t in enumerate(self.types):
            self.type_index.setdefault(id(t), i)
        for i, v in enumerate(self.values):
            self.value_index.setdefault(id(v), i)

    def _walk(self, treedef):
        data = treedef.node_data()
        if data is None:
            return
        self.types.append(data[0])
        self._aux(data[1])
        for child in treedef.children():
            self._walk(child)

    def _aux(self, aux):
        self.values.append(aux)
        if type(aux) in (tuple, list):
            for a in aux:
                self._aux(a)


def _encode_value(v, refs):
    if v is None:
        return ["N"]
    if v is _compat.missing():
        return ["M"]
    t = type(v)
    if t is bool:
        return ["b", v]
    if t is int:
        return ["i", v]
    if t is float:
        return ["f", repr(v)]
    if t is str:
        return ["s", v]
    if t in (tuple, list):
        return ["t" if t is tuple else "l", [_encode_value(x, refs) for x in v]]
    if t is np.dtype:
        return ["d", v.str]
    if isinstance(v, type) and (name := _class_name(v)) is not None:
        return ["c", *name]
    i = refs.value_index.get(id(v))
    if i is not None:
        return ["r", i]
    raise _Unstorable(f"its output structure holds a {t.__qualname__} that is not in its "
                      "arguments")


def _decode_value(e, refs):
    tag = e[0]
    if tag == "N":
        return None
    if tag == "M":
        return _compat.missing()
    if tag == "b" and type(e[1]) is bool:
        return e[1]
    if tag == "i" and type(e[1]) is int:
        return e[1]
    if tag == "f":
        return float(e[1])
    if tag == "s" and type(e[1]) is str:
        return e[1]
    if tag in ("t", "l"):
        items = [_decode_value(x, refs) for x in e[1]]
        return tuple(items) if tag == "t" else items
    if tag == "d":
        return np.dtype(str(e[1]))
    if tag == "c":
        return _named_class(str(e[1]), str(e[2]))
    if tag == "r" and type(e[1]) is int and 0 <= e[1] < len(refs.values):
        return refs.values[e[1]]
    raise _Bad(f"unknown value {str(e)[:40]}")


def _encode_tree(treedef, refs):
    data = treedef.node_data()
    if data is None:
        return "*"
    node_type, aux = data
    if node_type in _BUILTIN_NAMES:
        t = ["b", _BUILTIN_NAMES[node_type]]
    elif (name := _class_name(node_type)) is not None:
        t = ["c", *name]
    elif id(node_type) in refs.type_index:
        t = ["r", refs.type_index[id(node_type)]]
    else:
        raise _Unstorable(f"its output holds a {node_type.__qualname__} that is not in its "
                          "arguments")
    return [t, _encode_value(aux, refs), [_encode_tree(c, refs) for c in treedef.children()]]


_LEAF = jax.tree_util.tree_structure(0)


def _decode_tree(e, refs):
    if e == "*":
        return _LEAF
    (kind, *name), aux, children = e
    if kind == "b" and name[0] in _BUILTINS:
        node_type = _BUILTINS[name[0]]
    elif kind == "c":
        node_type = _named_class(str(name[0]), str(name[1]))
    elif kind == "r" and type(name[0]) is int and 0 <= name[0] < len(refs.types):
        node_type = refs.types[name[0]]
    else:
        raise _Bad(f"unknown node {str(e)[:40]}")
    return _compat.treedef_from_node(node_type, _decode_value(aux, refs),
                                     [_decode_tree(c, refs) for c in children])


def _avals(leaves):
    return [[list(x.shape), str(x.dtype)] for x in leaves]


# -- kernels ---------------------------------------------------------------------------------


_KERNELS = []


def _committed(tree):
    """`tree` with its arrays committed to the default device.

    `jax.jit` compiles a program once per placement of its arguments: an array that a
    computation returned is committed to its device, one made by `jnp.asarray` from NumPy is
    not, and the two make two compilations of the same program (the PALC step called with a
    state rebuilt on the host, as special points are located, compiled the step a second
    time: ~20 s on the coach). Outside a trace, every array argument of a kernel is therefore
    placed on the one device first (no copy for an array already there)."""
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    where = [i for i, x in enumerate(leaves)
             if isinstance(x, (np.ndarray, np.generic))
             or (isinstance(x, jax.Array) and not isinstance(x, jax.core.Tracer)
                 and not getattr(x, "_committed", False))]
    if not where:
        return tree
    device = jax.config.jax_default_device or jax.devices()[0]
    moved = jax.device_put([leaves[i] for i in where], device)
    for i, x in zip(where, moved):
        leaves[i] = x
    return jax.tree_util.tree_unflatten(treedef, leaves)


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

    def _split(self, args, kwargs):
        dyn, static = eqx.partition((args, kwargs), eqx.is_array)
        leaves, in_tree = jax.tree_util.tree_flatten(dyn)
        return static, in_tree, leaves

    def _path(self, key) -> pathlib.Path:
        return pathlib.Path(_STORE["dir"]) / f"{self.name}-{key}.kernel"

    def _store_path(self, *args, **kwargs) -> pathlib.Path:
        """The file the store reads for a call with these arguments (for tests)."""
        return self._path(self._cached_key(*self._split(args, kwargs)))

    def __call__(self, *args, **kwargs):
        args, kwargs = _committed((args, kwargs))
        if _STORE["dir"] is None:
            return self.jitted(*args, **kwargs)
        static, in_tree, leaves = self._split(args, kwargs)
        key = self._cached_key(static, in_tree, leaves)
        if key in self.unexportable:
            return self.jitted(*args, **kwargs)
        entry = self.loaded.get(key)
        if entry is None:
            try:
                entry = self._load_or_export(key, (args, kwargs), static, in_tree, leaves)
            except _compat.Unsupported as e:
                entry = None
                _warn_once(f"railjax: kernel store unavailable ({e}); kernels are compiled "
                           "in every process")
            if entry is None:
                self.unexportable.add(key)
                return self.jitted(*args, **kwargs)
            self.loaded[key] = entry
        call, out_tree = entry
        return jax.tree_util.tree_unflatten(out_tree, call(*leaves))

    def _load(self, path, key, refs, leaves):
        data = path.read_bytes()
        header, program = _unseal(_STORE["key"], path.name, data)
        try:
            head = json.loads(header)
            if head["kernel"] != self.name or head["key"] != key:
                raise _Bad("it was written for another kernel")
            if head["in_avals"] != _avals(leaves):
                raise _Bad("its argument shapes differ")
            out_tree = _decode_tree(head["out_tree"], refs)
            exported = jax.export.deserialize(bytearray(program))
        except _Bad:
            raise
        except Exception as e:  # noqa: BLE001 - any decoding failure means: recompile
            raise _Bad(f"it cannot be decoded ({type(e).__name__}: {e})") from e
        if out_tree.num_leaves != len(exported.out_avals):
            raise _Bad("its output structure does not match its program")
        return jax.jit(exported.call), out_tree

    def _load_or_export(self, key, tree, static, in_tree, leaves):
        path = self._path(key)
        try:
            _check_private(path.parent, "directory")
        except (_Refused, OSError) as e:
            _warn_once(f"railjax: not using the kernel store: {e}")
            return None
        refs = _Refs(tree)
        if path.exists():
            try:
                return self._load(path, key, refs, leaves)
            except (_Bad, OSError) as e:
                _warn_once(f"railjax: skipping the stored kernel {path.name}: {e}; "
                           "compiling it afresh")
        out_tree_box = []

        def flat(*lv):
            a, kw = eqx.combine(jax.tree_util.tree_unflatten(in_tree, lv), static)
            out = self.fn(*a, **kw)
            out_leaves, out_tree = jax.tree_util.tree_flatten(out)
            out_tree_box.append(out_tree)
            return out_leaves

        try:
            with _compat.equinox_checks_as_nan():
                exported = jax.export.export(jax.jit(flat))(*leaves)
            encoded = _encode_tree(out_tree_box[0], refs)
            if _decode_tree(encoded, refs) != out_tree_box[0]:
                raise _Unstorable("its output structure does not survive a round trip")
            head = {"kernel": self.name, "key": key, "in_avals": _avals(leaves),
                    "out_tree": encoded}
            program = exported.serialize()
        except (NotImplementedError, TypeError, ValueError, ImportError, _Unstorable) as e:
            _warn_once(f"railjax: kernel {self.name!r} cannot be stored ({e}); it is "
                       "compiled in every process")
            return None
        blob = _seal(_STORE["key"], path.name, json.dumps(head).encode(), bytes(program))
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "wb") as f:
                f.write(blob)
            os.replace(tmp, path)  # atomic: concurrent processes never read half a file
        except OSError as e:
            _warn_once(f"railjax: cannot write to the kernel store ({e}); kernels are kept "
                       "for this process only")
            tmp.unlink(missing_ok=True)
        return jax.jit(exported.call), out_tree_box[0]


def kernel(fn=None, *, name=None):
    """Decorator: a `Kernel` (a `filter_jit` that the kernel store can keep)."""
    if fn is None:
        return functools.partial(kernel, name=name)
    return Kernel(fn, name)
