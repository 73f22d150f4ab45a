"""The one place the numba compilation options are chosen.

Every kernel of the package is compiled with :func:`jit` (serial) or
:func:`jit_parallel` (``prange`` over the batch axis). Both come from the same
Python source, so a kernel has a single implementation whatever the batch size.

Options, and why:

* ``cache=True``: compiled code is kept under ``__pycache__`` so only the first
  import on a machine pays the compile time. numba checks only the file of the
  kernel it loads, not the files of the kernels it calls (the one-call step in
  ``task.py`` calls kernels of four modules), so an edit to ``observation.py``
  would leave that step running the old code, and so would an edit to the column
  indices of ``record.py``, which the kernels read as compiled-in constants.
  :func:`drop_stale_cache` therefore clears the package's cached kernels whenever
  the source of any of its modules has changed since they were compiled (in the
  package's ``__pycache__`` and under ``NUMBA_CACHE_DIR``; an installed release is
  replaced whole, and numba sees its new files).
* ``error_model="numpy"``: a float division by zero yields inf/nan instead of
  raising; every such place is guarded explicitly in the maths.
* no ``fastmath``: results must be bit-identical between a batch of B and B
  batches of one, and across processes. Fast-math reassociation would break it.

Named bundles: kernels take a few ``NamedTuple`` s of arrays (``sim.SimArrays``,
``controllers.C1Arrays``, ``record.RecordArrays``, ...) rather than dozens of positional arrays.
numba's dispatcher recognises a plain tuple's types in C but a named tuple's only in Python,
which costs about 2.5 us per bundle and call. A caller that calls one kernel with arguments of the
same types at every step (the one-call step of the single-env faces) therefore binds the compiled
function once (:func:`entry_point`) and calls it without the dispatcher: in a measurement of one
call with 45 arrays, 4.5 us that way against 6.5 us for 45 flat arguments through the dispatcher.

Threading layer: ``forksafe`` unless the user chose one (``NUMBA_THREADING_LAYER``).
numba's default picks GNU OpenMP when TBB is absent, and a process forked after
a parallel kernel ran under GNU OpenMP dies in its first parallel kernel
("fork() called from a process already using GNU OpenMP") while a
``multiprocessing.Pool`` waits on it for ever. ``forksafe`` picks TBB if it is
installed, else the ``workqueue`` layer, which survives fork. The package depends on
the ``tbb`` wheel where one exists (Linux and Windows on x86-64), whose library sits
where the loader does not look; :func:`preload_tbb` loads it by its path first, so
the default is TBB there, and ``workqueue`` elsewhere. A layer chosen that is not
fork-safe (``omp``, or ``default`` / ``threadsafe`` where TBB does not load, on GNU
OpenMP) gives one :class:`ForkUnsafeWarning` at import when ``multiprocessing``
would fork (its start method, or its default, is ``fork``). The package itself
never forks (``benchmarks/run.py`` spawns its workers).

Serial or parallel: the ``workqueue`` layer starts its threads at every parallel
region, which costs more than it saves at small and medium batches. On a 2-core
machine, in paired blocks of the closed loop (simulator + C1), parallel over serial
was 0.73x at B = 2048, 0.97x at B = 4096 and 1.4x at B = 8192. So under
``workqueue`` the parallel variants run from B = 8192; under a layer that keeps its
threads (TBB, or ``NUMBA_THREADING_LAYER=omp`` for processes that never fork) from
B = 64. The environment variable ``VFE_PARALLEL_MIN_BATCH`` sets the threshold
(0: never parallel). With one numba thread (``numba.set_num_threads(1)``, as in each
process of an evaluation's ``--workers``) the serial variants run at any batch: a
parallel region on one thread is the serial loop plus its launch. The two variants
give the same results bit for bit, so the choice changes speed only.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import sys
import types
import warnings

import numba

if "NUMBA_THREADING_LAYER" not in os.environ:
    numba.config.THREADING_LAYER = "forksafe"

#: Where the ``tbb`` wheel puts the library numba's TBB layer links, by platform (under ``sys.prefix``).
_TBB_LIBRARIES = {"linux": ("lib", "libtbb.so.12"), "win32": ("Library/bin", "tbb12.dll")}


def preload_tbb(prefixes: tuple[str, ...] | None = None) -> str | None:
    """Load the TBB library of the ``tbb`` wheel by its path, so that numba's TBB threading layer
    (which ``forksafe`` picks first) finds it without the user setting a loader path: the wheel puts
    it under the environment's ``lib/``, which the loader does not search. Returns the path loaded,
    or None (no wheel, another platform, or a layer chosen that is not TBB's)."""
    layer = str(numba.config.THREADING_LAYER).lower()
    where = _TBB_LIBRARIES.get(sys.platform)
    if where is None or layer not in ("forksafe", "default", "safe", "threadsafe", "tbb"):
        return None
    for prefix in prefixes if prefixes is not None else (sys.prefix, sys.base_prefix):
        path = os.path.join(prefix, *where[0].split("/"), where[1])
        if os.path.isfile(path):
            try:
                ctypes.CDLL(path, mode=getattr(ctypes, "RTLD_GLOBAL", 0))
            except OSError:
                continue
            return path
    return None


TBB_LIBRARY = preload_tbb()


class ForkUnsafeWarning(RuntimeWarning):
    """The threading layer in force does not survive ``fork`` (GNU OpenMP), and processes would fork."""


def fork_unsafe_layer() -> str | None:
    """Why numba's threading layer as configured here does not survive ``fork`` after a parallel
    kernel ran (the child dies in its first parallel kernel: "fork() called from a process already
    using GNU OpenMP"), or None where it does (TBB, ``workqueue``, an OpenMP that is not GNU's).
    GNU OpenMP is in force under ``omp``, and under ``default`` or ``threadsafe`` where TBB does
    not load (numba's ``forksafe``, this package's default, never picks it)."""
    layer = str(numba.config.THREADING_LAYER).lower()
    if layer not in ("omp", "default", "threadsafe") or (layer != "omp" and _tbb_loads()):
        return None
    try:
        from numba.np.ufunc import omppool
    except ImportError:
        return None
    if getattr(omppool, "openmp_vendor", None) != "GNU":
        return None
    return f"NUMBA_THREADING_LAYER={layer}" + ("" if layer == "omp" else " (GNU OpenMP, as TBB does not load)")


def _forks() -> bool:
    """Whether ``multiprocessing`` starts processes by ``fork``: its start method if one was set,
    else its default (the first of ``get_all_start_methods``); neither call sets one."""
    import multiprocessing

    method = multiprocessing.get_start_method(allow_none=True) or multiprocessing.get_all_start_methods()[0]
    return method == "fork"


def warn_if_fork_unsafe() -> bool:
    """One :class:`ForkUnsafeWarning` if the threading layer is not fork-safe
    (:func:`fork_unsafe_layer`) and ``multiprocessing`` would fork; returns whether it warned."""
    unsafe = fork_unsafe_layer()
    if unsafe is None or not _forks():
        return False
    warnings.warn(
        f"{unsafe} is not fork-safe: a process forked after a parallel kernel ran dies in its first "
        "parallel kernel, and a multiprocessing.Pool waits on it for ever. Start processes with "
        "multiprocessing.get_context('spawn') (or 'forkserver'), or leave NUMBA_THREADING_LAYER unset "
        "(forksafe: TBB, else workqueue)",
        ForkUnsafeWarning,
        stacklevel=2,
    )
    return True


#: The file, in each of the package's kernel caches, that holds the digest of its sources.
SOURCE_DIGEST_FILE = "kernel_sources.sha256"


def source_digest(package_dir: str) -> str:
    """SHA-256 of every module of ``package_dir``: kernels read the constants of modules without
    kernels (the column indices of ``record.py``) as compiled-in values, so any module counts."""
    digest = hashlib.sha256()
    for name in sorted(os.listdir(package_dir)):
        path = os.path.join(package_dir, name)
        if not name.endswith(".py") or not os.path.isfile(path):  # editor lock files, dangling links
            continue
        try:
            with open(path, "rb") as f:
                digest.update(name.encode() + b"\0" + f.read() + b"\0")
        except OSError:
            continue
    return digest.hexdigest()


def cache_dirs(package_dir: str) -> list[str]:
    """Where numba keeps the package's compiled kernels: its ``__pycache__``, and the folder under
    ``NUMBA_CACHE_DIR`` when that is set (numba's own naming of it)."""
    out = [os.path.join(package_dir, "__pycache__")]
    if numba.config.CACHE_DIR:
        try:  # numba names the folder after the source's directory
            from numba.core.caching import _CacheLocator

            sub = _CacheLocator.get_suitable_cache_subpath(os.path.join(package_dir, "_jit.py"))
        except (ImportError, AttributeError):  # pragma: no cover - another numba's layout
            return out
        out.append(os.path.join(numba.config.CACHE_DIR, sub))
    return out


def drop_stale_cache(package_dir: str, caches: list[str] | None = None) -> bool:
    """Remove numba's cached kernels (``*.nbi``, ``*.nbc``) from each of ``caches`` (default:
    :func:`cache_dirs`) that was not filled from the package's present sources (:func:`source_digest`);
    returns whether it removed any. A cache it cannot write (a read-only install) is left alone.

    A process started before an edit still holds the old code: a kernel it compiles for the first
    time afterwards is written to the cache from the old sources. Restart such processes after an
    edit (or clear ``__pycache__``)."""
    want, dropped = source_digest(package_dir), False
    for cache in caches if caches is not None else cache_dirs(package_dir):
        stamp = os.path.join(cache, SOURCE_DIGEST_FILE)
        try:
            with open(stamp) as f:
                if f.read() == want:
                    continue
        except OSError:
            pass
        try:
            os.makedirs(cache, exist_ok=True)
            for name in os.listdir(cache):
                path = os.path.join(cache, name)
                if name.endswith((".nbi", ".nbc")) and os.path.isfile(path):
                    os.remove(path)
                    dropped = True
            part = f"{stamp}.{os.getpid()}"
            with open(part, "w") as f:
                f.write(want)
            os.replace(part, stamp)  # whole or not at all, for processes importing at once
        except OSError:
            continue
    return dropped


drop_stale_cache(os.path.dirname(os.path.abspath(__file__)))

_OPTIONS = dict(cache=True, nogil=True, error_model="numpy")


def jit(fn):
    """Compile ``fn`` as a serial nopython kernel (helpers and small batches)."""
    return numba.njit(**_OPTIONS)(fn)


def jit_parallel(fn):
    """Compile ``fn`` twice: serial, and parallel over its ``prange`` loops.

    Returns the serial version with the parallel one attached as ``.parallel``;
    :func:`pick` chooses between them by batch size.
    """
    serial = numba.njit(**_OPTIONS)(fn)
    # numba's disk cache is keyed by the function's qualified name and ignores the
    # ``parallel`` flag: the twin needs a name of its own or it loads the serial build.
    twin = types.FunctionType(fn.__code__, fn.__globals__, fn.__name__ + "_parallel", fn.__defaults__, fn.__closure__)
    twin.__qualname__ = fn.__qualname__ + "_parallel"
    twin.__module__ = fn.__module__
    serial.parallel = numba.njit(parallel=True, **_OPTIONS)(twin)
    return serial


def entry_point(kernel, args: tuple):
    """The compiled function that ``kernel`` runs for arguments of the types of ``args`` (compiled,
    or loaded from the cache, now), to call without numba's type dispatch.

    The caller promises that every later call passes arguments of those same types: the compiled
    function converts its arguments by the types it was compiled for and checks none of them.
    Where numba does not offer the compiled function (another numba's layout), ``kernel`` itself."""
    try:
        signature = tuple(numba.typeof(a) for a in args)
        kernel.compile(signature)
        return kernel.get_overload(signature)
    except (AttributeError, KeyError, TypeError, ValueError):  # pragma: no cover - another numba
        return kernel


class Bound:
    """``kernel`` called through the compiled function of its first call's argument types
    (:func:`entry_point`), without numba's type dispatch at every later call.

    For an owner that builds every argument itself, so that their types cannot change: the
    simulator's step and evaluation, C1, the episode clock, the reward and the observations of a
    core, each holds its own. A named bundle then costs no more than its arrays; through the
    dispatcher it costs about 2.5 us a call. Pickled unbound (a compiled function does not pickle)."""

    __slots__ = ("kernel", "_call")

    def __init__(self, kernel):
        self.kernel, self._call = kernel, None

    def __call__(self, *args):
        call = self._call
        if call is None:
            call = self._call = entry_point(self.kernel, args)
        return call(*args)

    def __reduce__(self):
        return Bound, (self.kernel,)


def bound_pair(kernel) -> tuple[Bound, Bound]:
    """A :class:`Bound` of each variant of a :func:`jit_parallel` kernel: ``(serial, parallel)``;
    :func:`pick_bound` chooses by batch size."""
    return Bound(kernel), Bound(kernel.parallel)


def pick_bound(pair: tuple[Bound, Bound], batch: int) -> Bound:
    """The serial or parallel member of a :func:`bound_pair` (as :func:`pick`)."""
    return pair[1] if batch >= PARALLEL_MIN_BATCH and numba.get_num_threads() > 1 else pair[0]


def _parallel_pays() -> bool:
    """Whether the threading layer in force keeps its threads between parallel regions."""
    layer = str(numba.config.THREADING_LAYER).lower()
    if layer in ("omp", "tbb"):
        return True
    if layer == "workqueue":
        return False
    if _tbb_loads():  # forksafe, safe, threadsafe, default: TBB first when it loads
        return True
    return layer in ("default", "threadsafe") and _omp_loads()


def _tbb_loads() -> bool:
    try:
        from numba.np.ufunc import tbbpool  # noqa: F401
    except ImportError:
        return False
    return True


def _omp_loads() -> bool:
    try:
        from numba.np.ufunc import omppool  # noqa: F401
    except ImportError:
        return False
    return True


def _min_batch() -> int:
    text = os.environ.get("VFE_PARALLEL_MIN_BATCH")
    if text is None:
        return 64 if _parallel_pays() else 8192
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"VFE_PARALLEL_MIN_BATCH must be an integer >= 0, got {text!r}") from None
    if value < 0:
        raise ValueError(f"VFE_PARALLEL_MIN_BATCH must be an integer >= 0, got {text!r}")
    return NEVER if value == 0 else value


NEVER = 2**62
#: Batches at least this large use the parallel variant of a kernel (see the module docstring):
#: 64 under TBB or OpenMP, 8192 under ``workqueue``; ``VFE_PARALLEL_MIN_BATCH`` overrides it.
PARALLEL_MIN_BATCH = _min_batch()


def pick(kernel, batch: int):
    """The serial or parallel variant of a :func:`jit_parallel` kernel: the parallel one for a batch
    of at least :data:`PARALLEL_MIN_BATCH` envs when this thread may use more than one numba thread
    (with one, as in each process of an evaluation's ``--workers``, a parallel region is the serial
    loop plus its launch)."""
    return kernel.parallel if batch >= PARALLEL_MIN_BATCH and numba.get_num_threads() > 1 else kernel


warn_if_fork_unsafe()  # once, at import
