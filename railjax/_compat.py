"""Every private JAX or equinox API that railjax uses, in one place, with the versions it was
tested with.

The kernel store (`railjax._kernels`) needs four things that neither library exposes
publicly:

- `jax._src.compilation_cache.reset_cache`: makes a change of JAX's persistent-cache options
  take effect after the first compile of the process;
- `PyTreeDef.from_node_data_and_children` with `jax.tree_util.default_registry` (and
  `PyTreeDef.node_data`, `PyTreeDef.children`, undocumented): take a tree structure apart
  into node types and auxiliary data, and rebuild it (the stored output structure);
- equinox's `MISSING` sentinel (`equinox._module._flatten`), which appears in the
  auxiliary data of `eqx.Module` tree structures and is compared by identity;
- equinox's module-level `EQX_ON_ERROR` setting (`equinox._errors`), switched to `"nan"`
  while a kernel is traced for export (see `railjax._kernels`).

Outside the store, `backends_initialized()` reads `jax._src.xla_bridge.backends_are_initialized`
(whether JAX has created its backends yet; `railjax.set_cpu_threads` needs to know).

`unsupported()` says why the store cannot run on the installed versions (an untested
version, or one of these attributes missing), or `None`; the store then falls back to plain
`jit` with one warning. Nothing else in railjax imports a private module.
"""

import contextlib
import importlib
import importlib.metadata

import jax

# The versions the kernel store was tested with (the private attributes above exist there
# and behave as `railjax._kernels` expects).
TESTED = {"jax": ("0.10.2",), "jaxlib": ("0.10.2",), "equinox": ("0.13.8",)}

# (module, attribute) pairs the store reads; each must exist.
_PRIVATE = (
    ("jax._src.compilation_cache", "reset_cache"),
    ("equinox._module._flatten", "MISSING"),
    ("equinox._errors", "EQX_ON_ERROR"),
)


class Unsupported(RuntimeError):
    """A private API the kernel store needs is missing or behaves unexpectedly."""


def _version(lib: str) -> str:
    try:
        return importlib.metadata.version(lib)
    except importlib.metadata.PackageNotFoundError:
        return "?"


def unsupported() -> str | None:
    """Why the kernel store cannot run here, or `None` if it can."""
    for lib, versions in TESTED.items():
        v = _version(lib)
        if v not in versions:
            return (f"{lib} {v} is not a version the kernel store was tested with "
                    f"({', '.join(versions)})")
    for mod, attr in _PRIVATE:
        try:
            m = importlib.import_module(mod)
        except ImportError as e:
            return f"{mod} cannot be imported ({e})"
        if not hasattr(m, attr):
            return f"{mod}.{attr} is missing"
    if not hasattr(jax.tree_util, "default_registry"):
        return "jax.tree_util.default_registry is missing"
    for attr in ("from_node_data_and_children", "node_data", "children"):
        if not hasattr(jax.tree_util.PyTreeDef, attr):
            return f"jax.tree_util.PyTreeDef.{attr} is missing"
    return None


def _get(mod: str, attr: str):
    try:
        return getattr(importlib.import_module(mod), attr)
    except (ImportError, AttributeError) as e:
        raise Unsupported(f"{mod}.{attr} is missing ({e})") from e


def backends_initialized() -> bool:
    """Whether JAX has created its backends (True where that cannot be told)."""
    try:
        return bool(_get("jax._src.xla_bridge", "backends_are_initialized")())
    except Unsupported:
        return True


def reset_compilation_cache() -> None:
    """Make changed persistent-cache options take effect (JAX sets its cache up once)."""
    _get("jax._src.compilation_cache", "reset_cache")()


def missing():
    """equinox's `MISSING` sentinel (the value of an unset field in a Module's aux data)."""
    return _get("equinox._module._flatten", "MISSING")


def treedef_from_node(node_type, aux, children):
    """The tree structure of one node of type `node_type` over `children` (structures)."""
    try:
        make = jax.tree_util.PyTreeDef.from_node_data_and_children
        registry = jax.tree_util.default_registry
    except AttributeError as e:
        raise Unsupported(str(e)) from e
    return make(registry, (node_type, aux), children)


@contextlib.contextmanager
def equinox_checks_as_nan():
    """Trace with equinox's runtime checks (`eqx.error_if`) in `nan` mode: no host
    callbacks. The previous setting is restored on exit."""
    errors = importlib.import_module("equinox._errors")
    if not hasattr(errors, "EQX_ON_ERROR"):
        raise Unsupported("equinox._errors.EQX_ON_ERROR is missing")
    old = errors.EQX_ON_ERROR
    errors.EQX_ON_ERROR = "nan"
    try:
        yield
    finally:
        errors.EQX_ON_ERROR = old
