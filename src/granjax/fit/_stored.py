"""The fit's compiled programs, kept between processes: a later process loads the executable instead of building it.

JAX's persistent compilation cache keeps XLA's compiled code, keyed by the traced program,
so every process must still trace and lower a program to find it (0.25-0.35 s for the
fit's kernel, 0.1 s for the optimizer's step on the machine of benchmarks/results). A
stored `jax.export` saves the tracing but not the lowering, and loading one initialises
jaxlib's CPU LAPACK, which imports scipy.linalg (0.5-1 s). `compiled` therefore keeps the
compiled executable itself (`jax.experimental.serialize_executable`) beside the
compilation cache, and a later process loads it in milliseconds. The first process runs
the executable it stores, and a later one loads those very bytes, so a first and a later
run give the same numbers to the last digit. Only an executable compiled in the process is
stored: one that JAX's persistent cache served cannot be serialized again with its code.

A stored program is found by a key that holds everything it depends on: its name and
static arguments, the shapes and dtypes of its inputs, the XLA options it was compiled
with, the versions of granjax, jax and jaxlib, the backend and the machine's processor
(an executable holds machine code for it), and a hash of granjax's own source (so that
editing the code never loads a stale program). A model given by a function outside
granjax is never stored (`_describe`). Without a compilation cache directory
(``jax_compilation_cache_dir``) nothing is stored, and the programs are compiled in the
process as usual. Like JAX's own cache, a stored executable is trusted: loading one runs
code, so the folder must be the user's own.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import pathlib
import pickle
import platform
import threading

import jax

__all__ = ["after_lowering", "compiled"]

FOLDER = "granjax-compiled"
SUFFIX = ".xla"


def compiled(name, function, arguments, static, compiler_options=None):
    """``function`` compiled for ``arguments`` (ShapeDtypeStructs), loaded from the store where it is there.

    **Arguments:** a ``name`` for the program; ``function`` of flat arrays; their
    ``arguments`` as `jax.ShapeDtypeStruct`s; ``static``, a tuple of everything else the
    program depends on (reprs of it enter the key); XLA ``compiler_options``.

    **Returns:** the compiled program (a `jax.stages.Compiled`), called with arrays of those
    shapes.
    """
    try:
        from jax.experimental import serialize_executable
    except ImportError:  # a JAX without it: compiled in the process, as without a cache directory
        serialize_executable = None
    path = None if serialize_executable is None else _path(name, arguments, static, compiler_options)
    if path is not None and path.exists():
        try:
            program = serialize_executable.deserialize_and_load(*pickle.loads(path.read_bytes()))
        except Exception:  # a damaged or foreign file only costs the compilation
            pass
        else:
            _lowered()
            return program

    def program(*flat):
        return function(*flat)

    # The program's name enters the key of JAX's persistent cache: named after its own key, a
    # stored program never finds there an entry that another version of granjax left.
    program.__name__ = program.__qualname__ = name if path is None else path.stem.replace("-", "_")
    hits = _persistent_cache_hits()
    lowered = jax.jit(program).lower(*arguments)
    _lowered()
    program = lowered.compile(compiler_options=compiler_options)
    # An executable that JAX's persistent cache served serializes without its machine code (jaxlib
    # 0.10: "Function ... not found" when a later process runs it): only one compiled here is stored.
    if path is not None and _persistent_cache_hits() == hits:
        try:
            blob = pickle.dumps(serialize_executable.serialize(program))
        except Exception:  # a backend that cannot serialize its executables only costs the compilation next time
            return program
        _write(path, blob)
    return program


_counted = threading.local()
_waiting = threading.local()


@contextlib.contextmanager
def after_lowering(then):
    """Run ``then()`` once: when a program compiled in this block is lowered (or loaded), or at its end at latest.

    Tracing and lowering hold the GIL; XLA's compiling does not. Work started from ``then``
    (another program's tracing, in a thread) runs beside XLA instead of contending with the
    tracing.
    """
    _waiting.then = then
    try:
        yield
    finally:
        _lowered()


def _lowered():
    then, _waiting.then = getattr(_waiting, "then", None), None
    if then is not None:
        then()


@functools.cache
def _count_persistent_cache_hits():
    def count(event, **_):
        if event == "/jax/compilation_cache/cache_hits":
            _counted.hits = getattr(_counted, "hits", 0) + 1

    jax.monitoring.register_event_listener(count)


def _persistent_cache_hits():
    """How many programs JAX's persistent cache has served to this thread (it compiles in the calling thread)."""
    _count_persistent_cache_hits()
    return getattr(_counted, "hits", 0)


def _path(name, arguments, static, compiler_options=None):
    directory = jax.config.jax_compilation_cache_dir
    if not directory:
        return None
    described = [_describe(part) for part in static]
    if any(part is None for part in described):
        return None
    shapes = [(tuple(a.shape), str(a.dtype)) for a in jax.tree_util.tree_leaves(arguments)]
    options = sorted((compiler_options or {}).items())
    key = "|".join([name, repr(described), repr(shapes), repr(options), _environment()])
    return pathlib.Path(directory) / FOLDER / f"{name}-{hashlib.sha256(key.encode()).hexdigest()[:32]}{SUFFIX}"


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
    device = jax.devices()[0]
    return f"granjax {__version__} {source.hexdigest()} jax {jax.__version__} jaxlib {jaxlib.__version__} " \
           f"{device.platform} {device.device_kind} {device.client.platform_version} {_processor()} " \
           f"x64 {jax.config.jax_enable_x64}"


def _processor():
    """The processor and its instruction-set extensions: a stored executable holds machine code for them."""
    try:
        with open("/proc/cpuinfo") as info:
            lines = [line for line in info if line.startswith(("model name", "flags", "Features"))][:2]
    except OSError:
        lines = []
    return hashlib.sha256("".join(lines).encode()).hexdigest()[:16] + f" {platform.machine()} {platform.processor()}"


def _write(path, blob):
    """Write atomically, so that a process that reads while another writes never sees half a program."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_suffix(f".{os.getpid()}.tmp")
        temporary.write_bytes(blob)
        os.replace(temporary, path)
    except OSError:
        pass  # an unwritable store only costs the compilation next time
