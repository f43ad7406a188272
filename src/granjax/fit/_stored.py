"""The fit's compiled programs, stored once traced: a later process loads them instead of tracing again.

JAX's persistent compilation cache keeps XLA's compiled code, keyed by the traced program,
so every process must still trace the program to find it: 0.25-0.35 s for the fit's kernel
and 0.1 s for the optimizer's step on the machine of benchmarks/results, as much as the
rest of a warm start. `compiled` therefore exports the traced program (`jax.export`,
StableHLO) beside the compilation cache, and a later process loads that and compiles it,
which the compilation cache answers. Every process, the first included, runs the exported
program, so that a first and a later run give the same numbers to the last digit.

A stored program is found by a key that holds everything it depends on: its name and
static arguments, the shapes and dtypes of its inputs, the versions of granjax, jax and
jaxlib, the backend, and a hash of granjax's own source (so that editing the code never
loads a stale program). A model given by a function outside granjax is keyed by that
function's source; where the source cannot be read, nothing is stored. Without a
compilation cache directory (``jax_compilation_cache_dir``) nothing is stored either, and
the programs are compiled in the process as usual.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pathlib

import jax

__all__ = ["compiled"]

FOLDER = "granjax-exported"


def compiled(name, function, arguments, static, compiler_options=None):
    """``function`` compiled for ``arguments`` (ShapeDtypeStructs), through a stored export where possible.

    **Arguments:** a ``name`` for the program; ``function`` of flat arrays; their
    ``arguments`` as `jax.ShapeDtypeStruct`s; ``static``, a tuple of everything else the
    program depends on (reprs of it enter the key); XLA ``compiler_options``.

    **Returns:** the compiled program (a `jax.stages.Compiled`), called with arrays of those
    shapes.
    """
    path = _path(name, arguments, static)
    exported = None
    if path is not None and path.exists():
        try:
            exported = jax.export.deserialize(bytearray(path.read_bytes()))
        except Exception:  # a damaged or foreign file only costs the tracing
            exported = None
    if exported is None:
        exported = jax.export.export(jax.jit(function))(*arguments)
        if path is not None:
            _write(path, exported.serialize())
    return jax.jit(exported.call).lower(*arguments).compile(compiler_options=compiler_options)


def _path(name, arguments, static):
    directory = jax.config.jax_compilation_cache_dir
    if not directory:
        return None
    described = [_describe(part) for part in static]
    if any(part is None for part in described):
        return None
    shapes = [(tuple(a.shape), str(a.dtype)) for a in jax.tree_util.tree_leaves(arguments)]
    key = "|".join([name, repr(described), repr(shapes), _environment()])
    return pathlib.Path(directory) / FOLDER / f"{name}-{hashlib.sha256(key.encode()).hexdigest()[:32]}.jaxexport"


def _describe(part):
    """A stable text for a static argument; None where there is none, and the program is not stored.

    A function has one only if it is granjax's own and defined at a module's top level: a
    nested function, or any of a user's, may hold values that no text of it shows (a closure's
    cells, globals), and two different ones must never share a stored program.
    """
    if hasattr(part, "__dataclass_fields__"):
        described = [_describe(getattr(part, field)) for field in part.__dataclass_fields__]
        return None if any(item is None for item in described) else f"{type(part).__qualname__}{described!r}"
    if callable(part) and not isinstance(part, type):
        module, qualname = getattr(part, "__module__", None) or "", getattr(part, "__qualname__", "<locals>")
        if module.startswith("granjax.") and "<locals>" not in qualname and not getattr(part, "__closure__", None):
            return f"{module}.{qualname}"
        return None
    if isinstance(part, (tuple, list)):
        described = [_describe(item) for item in part]
        return None if any(item is None for item in described) else repr(described)
    return repr(part)


@functools.cache
def _environment():
    import jaxlib

    from .. import __version__

    source = hashlib.sha256()
    package = pathlib.Path(__file__).resolve().parents[1]
    for file in sorted(package.rglob("*.py")):
        source.update(file.read_bytes())
    return f"granjax {__version__} {source.hexdigest()} jax {jax.__version__} jaxlib {jaxlib.__version__} " \
           f"{jax.default_backend()} x64 {jax.config.jax_enable_x64}"


def _write(path, blob):
    """Write atomically, so that a process that reads while another writes never sees half a program."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp")
        temporary.write_bytes(blob)
        os.replace(temporary, path)
    except OSError:
        pass  # an unwritable store only costs the tracing next time
