"""One switch for the compiled core: numba's ``njit`` or the same functions interpreted.

As poliastro's ``core/_jit.py``: every CPU-heavy equation of the core (vehicle
(1)-(2), actuators, RK4, prefilters and (3), the controllers' laws, the closed
loop) is a plain function over floats and float64 arrays, decorated with
:func:`jit`. With numba installed it is compiled (``nopython``, ``nogil``, no
``fastmath``: IEEE arithmetic as written, so the same compiled function gives the
same bits wherever it is called from: the direct engine's loop, a node, a batch
of runs). Without numba, or with ``HSV_ROS_JIT=0`` in the environment, the same
functions run interpreted: about two orders of magnitude slower, and not
bit-equal to the compiled ones in the last bit (libm and numba's own math), which
the one-line note printed on import says.

Compiled code is cached on disk (``cache=True``) in
``$XDG_CACHE_HOME/hsv_ros/numba-<fingerprint>`` (``~/.cache`` by default, or
under ``NUMBA_CACHE_DIR`` when set): the fingerprint hashes every source file of
the compiled core, because numba's own cache check looks only at a function's own
file, not at the files of the functions it calls. ``python -m hsv_ros.jit``
compiles everything and says how long it took (``make venv`` runs it).

Compilation is lazy: a function is compiled (or loaded from the cache) when it
is first called, and numba itself is imported then (:func:`activate`: about 0.5 s
here), so a process that never steps the loop (``hsv info``, the recorder node, a
bad command line) pays nothing for it. Entry points (functions called from Python
or passed as a controller step) declare their signature; :func:`ready` compiles
one for it before it is passed as a first-class function, and
:func:`compile_all` compiles every entry point (``python -m hsv_ros.jit``).
Helpers called only from compiled code are typed from their callers.
"""
from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

F = TypeVar('F', bound=Callable[..., Any])

_OFF = ('0', 'false', 'no', 'off')
_PACKAGE = Path(__file__).resolve().parent
_READY = threading.Lock()
#: Every entry point: the function and its signature (text, extra type names), for :func:`compile_all`.
ENTRY_POINTS: list[tuple[Any, str, dict[str, Any]]] = []

numba: Any = None
_types: Any = None
if os.environ.get('HSV_ROS_JIT', '1').strip().lower() in _OFF:
    COMPILED, WHY_INTERPRETED = False, 'HSV_ROS_JIT=0'
elif importlib.util.find_spec('numba') is None:
    COMPILED, WHY_INTERPRETED = False, 'numba is not installed'
else:
    COMPILED, WHY_INTERPRETED = True, ''
if not COMPILED:
    print(f'hsv_ros: the core runs interpreted ({WHY_INTERPRETED}): the same equations, '
          'about 100x slower, not bit-equal to compiled runs', file=sys.stderr)

def fingerprint(package: Path = _PACKAGE) -> str:
    """A hash of every source file of ``package`` that holds compiled functions (and this one)."""
    h = hashlib.sha256()
    for path in sorted(package.rglob('*.py')):
        text = path.read_bytes()
        if b'@jit' in text or path.name == 'jit.py':
            h.update(str(path.relative_to(package)).encode() + b'\0' + text + b'\0')
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """Where compiled functions are kept for this version of the sources."""
    base = os.environ.get('NUMBA_CACHE_DIR') or os.path.join(
        os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache'), 'hsv_ros')
    return Path(base) / f'numba-{fingerprint()}'


#: Signature type of a controller's compiled step (:mod:`hsv_ros.control.base`):
#: ``step(x, p, y, ref, cmd, internals)``, all contiguous float64 vectors. Until numba is imported
#: (:func:`activate`) the name of that type, which signatures may use in their ``types``.
CONTROL_STEP: Any = 'CONTROL_STEP'
_ACTIVATION = threading.RLock()
_ACTIVE = False


class _Lazy:
    """A core function before numba is imported (a process that never steps never imports it: 0.5 s).

    Calling it, or asking for what only its dispatcher has, imports numba and makes the dispatchers of
    every function decorated so far (:func:`activate`); the modules' globals then hold the dispatchers.
    """

    def __init__(self, fn: Callable[..., Any], make: Callable[[], Any], signature: str | None,
                 types: dict[str, Any]) -> None:
        functools.update_wrapper(self, fn)
        self.py_func = fn
        self._make = make
        self._dispatcher: Any = None
        if signature is not None:
            self.hsv_signature = (signature, types)

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return dispatcher(self)(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name.startswith('__') or name in ('_make', '_dispatcher', 'py_func', 'hsv_signature'):
            raise AttributeError(name)
        return getattr(dispatcher(self), name)


_LAZY: list[_Lazy] = []


def dispatcher(fn: Any) -> Any:
    """The numba dispatcher of a core function (``fn`` itself once numba is imported or when interpreted)."""
    if isinstance(fn, _Lazy):
        activate()
        return fn._dispatcher
    return fn


def activate() -> None:
    """Import numba and make the dispatcher of every core function decorated so far (once a process);
    every module that defines some gets its globals pointed at them (their compiled callers are typed
    from those globals)."""
    global numba, _types, CONTROL_STEP, _ACTIVE
    if _ACTIVE or not COMPILED:
        return
    with _ACTIVATION:
        if _ACTIVE:
            return
        import numba as _numba
        from numba import types as _numba_types
        numba, _types = _numba, _numba_types
        numba.config.CACHE_DIR = str(cache_dir())
        vec = _types.float64[::1]
        CONTROL_STEP = _types.FunctionType(_types.void(vec, vec, vec, vec, vec, vec))
        for lazy in _LAZY:
            lazy._dispatcher = lazy._make()
        modules = {sys.modules[__name__]} | {sys.modules[lazy.py_func.__module__] for lazy in _LAZY
                                              if lazy.py_func.__module__ in sys.modules}
        for module in modules:
            for name, value in list(vars(module).items()):
                if isinstance(value, _Lazy):
                    setattr(module, name, value._dispatcher)
        _ACTIVE = True


def _stack_vector() -> Any:
    """:func:`local_array` of compiled code: a numba intrinsic putting ``size`` float64 on the caller's stack
    and making an array of them that owns no memory (no meminfo: nothing to count references of); called
    from Python (an interpreted core function while the core is compiled) it is ``np.empty(size)``."""
    from numba.core import cgutils
    from numba.core.errors import TypingError
    from numba.core.extending import _Intrinsic
    from numba.np.arrayobj import populate_array

    vector = _types.float64[::1]

    def definition(typingctx: Any, size: Any) -> Any:
        if not isinstance(size, _types.IntegerLiteral):
            raise TypingError(f'local_array: the size must be a constant, got {size}')
        count = size.literal_value

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            length = context.get_constant(_types.intp, count)
            scalar = context.get_value_type(_types.float64)
            data = cgutils.alloca_once(builder, scalar, size=length)  # type: ignore[no-untyped-call]
            itemsize = context.get_constant(_types.intp, 8)
            shape = cgutils.pack_array(builder, [length])  # type: ignore[no-untyped-call]
            strides = cgutils.pack_array(builder, [itemsize])  # type: ignore[no-untyped-call]
            array = context.make_array(vector)(context, builder)
            populate_array(array, data=data, shape=shape, strides=strides, itemsize=itemsize,  # type: ignore[no-untyped-call]
                           meminfo=None)
            return array._getvalue()

        return vector(size), codegen

    class StackVector(_Intrinsic):  # type: ignore[misc]
        def __call__(self, size: int) -> Any:
            return _interpreted_local_array(size)

    made = StackVector('local_array', definition)
    made._register()
    return made


def _interpreted_local_array(size: int) -> Any:
    """A scratch vector of ``size`` float64 (a constant) on the stack of the compiled function that
    calls it: no allocation, valid until that function returns (never return or keep it).
    Interpreted: ``np.empty(size)``."""
    import numpy as np
    return np.empty(size)


local_array: Any = _interpreted_local_array
if COMPILED:
    local_array = _Lazy(_interpreted_local_array, _stack_vector, None, {})
    _LAZY.append(local_array)


def _signature(text: str, names: dict[str, Any]) -> Any:
    """A numba signature from its text (``f8``, ``i8``, ``b1`` and numba's type names); a name given as
    the string ``'CONTROL_STEP'`` is that type."""
    names = {k: (CONTROL_STEP if v == 'CONTROL_STEP' else v) for k, v in names.items()}
    return eval(text, {}, {**vars(_types), 'f8': _types.float64, 'i8': _types.int64,
                           'b1': _types.boolean, **names})


def jit(signature: str | None = None, *, types: dict[str, Any] | None = None,
        inline: bool = False, heap: bool = False) -> Callable[[F], F]:
    """Compile a core function with numba (or leave it a plain function, see the module docstring).

    :param signature: numba signature text (``'f8(f8, f8[::1])'``) of an entry point (a function
        called from Python); ``None`` for a helper typed from its compiled callers.
    :param types: names the signature text uses beyond numba's own (``{'step_t': CONTROL_STEP}``).
    :param inline: numba inlines it into its compiled callers (``inline='always'``, in numba's own IR,
        before LLVM). For a helper called every RK4 stage or period with array slices: a call numba
        compiles separately takes each array as seven arguments, which LLVM's inliner does not remove.
        The same operations in the same order: the same bits. Called from Python, it is compiled as any.
    :param heap: let the function make arrays on the heap (``np.empty``, array expressions, a returned
        array). Off, it is compiled without numba's runtime (``_nrt=False``): no array counts references
        to its memory, so no view, slice or call pays an atomic add and its release (a fifth of the
        closed loop's time; docs/design.md, "The compiled core"); scratch vectors come from :func:`local_array`.
        A function that allocates without it does not compile (:func:`ready` says so in one line).
    """

    def decorate(fn: F) -> F:
        if not COMPILED:
            return fn

        def make() -> Any:
            d = numba.njit(cache=True, nogil=True, fastmath=False, error_model='numpy', _nrt=heap,
                           inline='always' if inline else 'never')(fn)
            if signature is not None:
                d.hsv_signature = (signature, types or {})
            return d

        if _ACTIVE:
            made = make()
        else:
            made = _Lazy(fn, make, signature, types or {})
            _LAZY.append(made)
        if signature is not None:
            ENTRY_POINTS.append((made, signature, types or {}))
        return made  # type: ignore[no-any-return]

    return decorate


#: What numba says of an array made in a function compiled without its runtime (``heap=False``): by
#: ``np.empty``/``np.array`` and by an array expression.
_HEAP_MESSAGES = ('Only accept returning of array passed into the function as argument', '_ol_array_allocate')


def ready(fn: F) -> F:
    """``fn`` compiled for its declared signature (from the cache when it is there), and for that one
    only: what a function needs before it is handed to compiled code as a first-class function.

    Closing it to other signatures (``disable_compile``) is what makes numba pass a controller's step
    into :func:`hsv_ros.simulation.fly` as a function pointer: while a dispatcher may still compile,
    numba specialises the caller on the dispatcher itself instead, a compile in every process that
    pollutes the disk cache with entries it cannot load again.

    A function that makes heap arrays without ``jit(heap=True)`` raises ``TypeError`` saying so.
    An unreadable cache entry (a truncated or overwritten index: numba's loader raises on it, in every
    later process) is dropped and the function compiled again, with one line on stderr.
    """
    declared = getattr(fn, 'hsv_signature', None)
    if declared is None:
        return fn
    d = dispatcher(fn)
    with _READY:  # the batch engine's threads build their runs at once
        if getattr(d, '_can_compile', False):
            signature = _signature(*declared)
            try:
                d.compile(signature)
            except Exception as exc:
                import traceback

                if any(m in str(exc) for m in _HEAP_MESSAGES):
                    raise TypeError(f'{interpreted(fn).__qualname__} makes an array on the heap (np.empty, np.array, '
                                    'an array expression): hsv_ros.jit.jit compiles without numba\'s runtime; take '
                                    'scratch vectors from hsv_ros.jit.local_array(n), or decorate it with '
                                    'jit(..., heap=True)') from exc
                if not any('numba/core/caching' in f.filename for f in traceback.extract_tb(exc.__traceback__)):
                    raise
                d._cache.flush()
                print(f'hsv_ros: the compiled-core cache entry of {interpreted(fn).__qualname__} could not be read '
                      f'({type(exc).__name__}: {exc}); compiling it again', file=sys.stderr)
                d.compile(signature)
            d.disable_compile()
    return d  # type: ignore[no-any-return]


def _import_core() -> None:
    """Import every module that defines entry points."""
    import importlib

    for name in ('hsv_ros.simulation', 'hsv_ros.batch'):
        importlib.import_module(name)


def _entry_name(fn: Any) -> str:
    """``module:qualname`` of an entry point (what a worker process of :func:`compile_all` is sent)."""
    py = interpreted(fn)
    return f'{py.__module__}:{py.__qualname__}'


def _named(name: str) -> Any:
    """The entry point ``module:qualname``."""
    import importlib

    module, _, qualname = name.partition(':')
    return getattr(importlib.import_module(module), qualname)


def _compile_named(name: str) -> None:
    """Compile entry point ``module:qualname`` into the disk cache (a worker of :func:`compile_all`)."""
    ready(_named(name))


def cache_subpath(py_file: Path) -> str:
    """The folder of :func:`cache_dir` where numba keeps the functions of ``py_file``: its folder's name and the
    SHA-1 of that folder's absolute path (numba's ``_CacheLocator.get_suitable_cache_subpath``, which
    ``tests/test_jit.py`` checks this against): one checkout's cache is not another's."""
    folder = os.path.dirname(os.path.abspath(py_file))
    return f'{os.path.basename(folder)}_{hashlib.sha1(folder.encode()).hexdigest()}'


def first_compile() -> bool:
    """Whether this checkout's closed loop (:func:`hsv_ros.simulation.fly`) is not in the disk cache yet (and the
    core is compiled): the same sources at another path share :func:`cache_dir` but not its entries."""
    folder = cache_dir() / cache_subpath(_PACKAGE / 'simulation.py')
    return COMPILED and not any(folder.glob('simulation.fly-*.nbi'))


def compile_all(jobs: int = 1) -> float:
    """Compile (or load) every entry point of the core; the seconds it took.

    With ``jobs > 1`` on a first compile (:func:`first_compile`: this checkout's loop not in the disk cache)
    the entry points are compiled into the cache first by that many worker processes, the longest sources
    first, and then loaded here (the I&I controller's step is about half of a first compile, so two
    processes save a fifth of it: docs/design.md, "Why numba").
    """
    start = time.perf_counter()
    _import_core()
    if jobs > 1 and first_compile():
        import inspect
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        names = sorted({_entry_name(fn) for fn, _, _ in ENTRY_POINTS},
                       key=lambda n: -len(inspect.getsource(interpreted(_named(n)))))
        workers = min(jobs, len(names), os.cpu_count() or 1)  # more than the cores only costs memory
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context('spawn')) as pool:
            list(pool.map(_compile_named, names))
    for fn, _, _ in list(ENTRY_POINTS):
        ready(fn)
    return time.perf_counter() - start


def interpreted(fn: F) -> F:
    """The Python function behind a compiled one (itself when the core runs interpreted)."""
    return getattr(fn, 'py_func', fn)


def variant(fn: F, signature: str | None = None, **replace: Any) -> F:
    """``fn`` with some of the globals it calls replaced, compiled anew. Tests fly the paper's
    misprinted equations this way.

    The copy is cached under a name of its own that hashes the replacements' code, so a changed
    replacement is compiled again.

    :param signature: as for :func:`jit`; ``replace``: global name -> the function to call instead.
    """
    import types

    activate()  # the globals copied below must be the dispatchers
    py = interpreted(fn)
    h = hashlib.sha256()
    for name, f in sorted(replace.items()):
        code = interpreted(f).__code__
        h.update(name.encode() + code.co_code + repr(code.co_consts).encode() + repr(code.co_names).encode())
    qualname = f'{py.__qualname__}_variant_{h.hexdigest()[:12]}'
    copy = types.FunctionType(py.__code__.replace(co_name=qualname, co_qualname=qualname),
                              {**py.__globals__, **replace}, qualname, py.__defaults__, py.__closure__)
    copy.__qualname__ = qualname
    return jit(signature)(copy)  # type: ignore[return-value]


def main() -> None:
    """``python -m hsv_ros.jit [--jobs N]``: compile every entry point (N processes: default one per core, at
    most 4) and say how long it took."""
    import argparse

    from hsv_ros import jit  # the registry of the imported module, not of this __main__

    parser = argparse.ArgumentParser(prog='python -m hsv_ros.jit', description='compile the core into its cache')
    parser.add_argument('--jobs', type=int, default=min(4, os.cpu_count() or 1),
                        help='worker processes for a first compile (default: one per core, at most 4; '
                             'never more than the cores)')
    jobs = max(1, parser.parse_args().jobs)
    jobs = min(jobs, os.cpu_count() or 1)
    parallel = jobs > 1 and jit.first_compile()
    seconds = jit.compile_all(jobs)
    what = f'compiled (cache {jit.cache_dir()})' if jit.COMPILED else f'interpreted ({jit.WHY_INTERPRETED})'
    print(f'hsv_ros core {what}: {len(jit.ENTRY_POINTS)} entry points ready in {seconds:.1f} s'
          + (f' (a first compile, {jobs} processes)' if parallel else ''))


if __name__ == '__main__':
    main()
