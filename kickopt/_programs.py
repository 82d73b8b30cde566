"""Traced programs kept on disk, so that a warm CLI call neither traces nor compiles.

JAX's persistent compilation cache skips XLA's compile on a warm start but not the tracing
and lowering that compute its key: for the solver that is a second and a half on this
project's 2-core machine, as long as the rest of a warm ``kickopt solve``. Here each
program is also exported (``jax.export``) the first time it runs: a later process
deserialises the StableHLO and calls it, and the compiled executable then comes from the
persistent cache. The key covers everything the trace depends on: the function, the static
part of its arguments (pytree structure and static fields), the shapes and dtypes of the
arrays, the source of the package and the versions of jax and jaxlib. On a cold start
:func:`prefetch` (or :func:`call` inside :func:`prefetching`) traces a program and leaves
XLA to compile it in a worker thread while the caller traces the next one.

Process-wide and off by default: :func:`kickopt._config.configure_jax` turns it on for the
CLI, next to the compilation cache; library calls and tests run the functions directly.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import contextvars
import functools
import hashlib
import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path

import equinox as eqx
import jax

_directory: Path | None = None
_loaded: dict[str, tuple] = {}
_pending: dict[str, concurrent.futures.Future] = {}
_jitted: dict[tuple, Callable] = {}
_executor: concurrent.futures.ThreadPoolExecutor | None = None
_prefetching = contextvars.ContextVar("kickopt_prefetching", default=False)


def enable(directory: Path | None) -> None:
    """Keep exported programs in ``directory`` (``None`` turns it off)."""
    global _directory
    wait()
    _directory = directory
    _loaded.clear()
    _pending.clear()


def enabled() -> bool:
    """Whether programs are kept on disk (and :func:`prefetch` does anything)."""
    return _directory is not None


def wait() -> None:
    """Wait for background compiles (:func:`prefetch`) to finish."""
    for future in list(_pending.values()):
        future.exception()


@functools.cache
def _source_digest() -> str:
    digest = hashlib.blake2s(jax.__version__.encode())
    here = Path(__file__).parent
    for path in sorted(here.glob("*.py")):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _write_atomically(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def _key(name: str, args) -> tuple[str, list, object, object]:
    dynamic, static = eqx.partition(args, eqx.is_array)
    leaves, treedef = jax.tree.flatten(dynamic)
    signature = repr((name, treedef, static, [(leaf.shape, str(leaf.dtype)) for leaf in leaves],
                      jax.default_backend()))
    key = hashlib.blake2s((signature + _source_digest()).encode()).hexdigest()[:32]
    return key, leaves, static, treedef


def call(name: str, fn: Callable, *args, compiler_options: dict | None = None):
    """``eqx.filter_jit(fn)(*args)``, through an exported program on disk when enabled.

    Arguments:
        name: a name for the program (part of the key and the file name).
        fn: the function, unjitted; its array arguments are traced, the rest is static.
        args: its arguments.
        compiler_options: XLA options for its compile (e.g.
            :data:`kickopt._flight.SINGLE_FLIGHT_COMPILER_OPTIONS`).

    Returns:
        What ``fn`` returns.
    """
    if _prefetching.get():
        prefetch(name, fn, *args, compiler_options=compiler_options)
        raise _Prefetched
    if _directory is None:
        return filter_jit(fn, compiler_options)(*args)
    key, leaves, static, treedef = _key(name, args)
    if key not in _loaded:
        future = _pending.pop(key, None)
        loaded = None if future is None else future.result()
        _loaded[key] = (loaded if loaded is not None
                        else (*_prepare(name, key, fn, static, treedef, leaves), None))
    exported, out_tree, compiled = _loaded[key]
    if exported is None:  # not exportable (e.g. a host callback): plain jit
        return filter_jit(fn, compiler_options)(*args)
    if compiled is None and compiler_options:
        try:
            compiled = jax.jit(exported.call).lower(*leaves).compile(compiler_options)
            _loaded[key] = (exported, out_tree, compiled)
        except Exception:  # noqa: BLE001 (the plain call compiles it instead)
            compiled = None
    if compiled is not None:
        try:
            return jax.tree.unflatten(out_tree, compiled(*leaves))
        except (TypeError, ValueError):  # argument types differ from the prefetch's
            pass
    return jax.tree.unflatten(out_tree, exported.call(*leaves))


class _Prefetched(Exception):  # noqa: N818 (control flow, not an error)
    """Raised by :func:`call` inside :func:`prefetching` once its program is prefetched."""


@contextlib.contextmanager
def prefetching():
    """Within this context the first :func:`call` prefetches its program (see
    :func:`prefetch`) and ends the block: running a function inside it readies the program it
    would run, with no second copy of the code that builds the arguments, and no caller ever
    receives a result that was not computed."""
    token = _prefetching.set(True)
    try:
        yield
    except _Prefetched:
        pass
    finally:
        _prefetching.reset(token)


def prefetch(name: str, fn: Callable, *args, compiler_options: dict | None = None) -> None:
    """Trace (or load) the program :func:`call` will run, and compile it in the background.

    The trace is Python and runs here; XLA's compile runs outside Python's lock, in a worker
    thread, while the caller goes on: on a cold start the solver compiles while the
    clean-entry check is traced, and both compile at once on two cores. On a warm start
    (the exported program on disk) the worker also deserialises and lowers it, and the
    caller goes straight on. Nothing happens when the cache is off (library calls compile
    on first use, as jit does).

    Arguments:
        name, fn, compiler_options: as for :func:`call`.
        args: arguments of the same shapes, dtypes and static parts as the later call.
    """
    global _executor
    if _directory is None:
        return
    key, leaves, static, treedef = _key(name, args)
    if key in _loaded or key in _pending:
        return
    if _executor is None:
        _executor = concurrent.futures.ThreadPoolExecutor(2, thread_name_prefix="kickopt-compile")
    path = _exported_path(name, key)
    if path.exists():
        # Warm: deserialise, lower and load in the background too, so that the caller goes
        # on to run the programs already loaded (XLA computes outside Python's lock) while
        # the next ones are lowered. A file that does not load is left to the call.
        def load_it():
            try:
                exported, out_tree = _deserialize(path)
                lowered = jax.jit(exported.call).lower(*leaves)
                return exported, out_tree, lowered.compile(compiler_options)
            except Exception:  # noqa: BLE001 (the call prepares it afresh)
                return None

        _pending[key] = _executor.submit(load_it)
        return
    exported, out_tree = _prepare(name, key, fn, static, treedef, leaves)
    if exported is None:
        _loaded[key] = (None, None, None)
        return
    try:
        lowered = jax.jit(exported.call).lower(*leaves)
    except Exception:  # noqa: BLE001 (the call compiles it instead)
        _loaded[key] = (exported, out_tree, None)
        return

    def compile_it():
        try:
            return exported, out_tree, lowered.compile(compiler_options)
        except Exception:  # noqa: BLE001 (the call compiles it instead)
            return exported, out_tree, None

    _pending[key] = _executor.submit(compile_it)


def _exported_path(name: str, key: str) -> Path:
    return _directory / "exported" / f"{name}-{key}.bin"


def _deserialize(path: Path):
    blob = pickle.loads(path.read_bytes())
    return jax.export.deserialize(blob["program"]), blob["out_tree"]


def _prepare(name, key, fn, static, treedef, leaves):
    path = _exported_path(name, key)
    try:
        exported, out_tree = _deserialize(path)
    except Exception:  # noqa: BLE001 (missing, partial or stale: export afresh)
        exported, out_tree = _export(path, fn, static, treedef, leaves)
    return exported, out_tree


def filter_jit(fn: Callable, compiler_options: dict | None = None) -> Callable:
    """``eqx.filter_jit(fn)`` (one per function), compiled with ``compiler_options``: array
    arguments traced, the rest static."""
    key = (fn, tuple(sorted((compiler_options or {}).items())))
    if key not in _jitted:
        plain = eqx.filter_jit(fn)
        if not compiler_options:
            _jitted[key] = plain
        else:
            @functools.partial(jax.jit, static_argnums=1, compiler_options=compiler_options)
            def jitted(dynamic, static):
                return fn(*eqx.combine(dynamic, static))

            def split(*args):
                dynamic, static = eqx.partition(args, eqx.is_array)
                # Inside another trace (jit, grad, vmap) the outermost compile's options
                # apply: JAX takes them on a top-level jit only.
                if any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(dynamic)):
                    return plain(*args)
                return jitted(dynamic, static)

            _jitted[key] = split
    return _jitted[key]


def _export(path: Path, fn, static, treedef, leaves):
    out_tree = []

    def flat(*leaves):
        out = fn(*eqx.combine(jax.tree.unflatten(treedef, leaves), static))
        out_leaves, tree = jax.tree.flatten(out)
        out_tree.append(tree)
        return out_leaves

    specs = [jax.ShapeDtypeStruct(leaf.shape, leaf.dtype) for leaf in leaves]
    try:
        exported = jax.export.export(jax.jit(flat))(*specs)
        blob = {"program": exported.serialize(), "out_tree": out_tree[0]}
        path.parent.mkdir(parents=True, exist_ok=True)
        _write_atomically(path, pickle.dumps(blob))
    except Exception:  # noqa: BLE001 (any failure only costs the speed-up)
        return None, None
    return exported, out_tree[0]
