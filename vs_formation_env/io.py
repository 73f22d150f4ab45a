"""Fault-safe file writing: every file the project writes goes to a temporary name and is renamed.

A crash mid-write leaves the old file or none, never a truncated one
(``os.replace`` is atomic on POSIX and Windows for paths on one filesystem).
A folder of outputs is written the same way (:func:`replaced_folder`): into a
fresh sibling, then swapped in whole, so a reader finds the old set or the
new one, never a mix. :func:`folder_lock` is the one writer's lock of an output
folder: every command that writes one (``baselines.evaluate``, ``train.evaluate``,
both trainers, and any new one, in one call: ``with folder_lock(out): ...``) holds
it for its whole run, keyed by the real folder (symlinks resolved), so a second
writer of the same folder is refused, and the leftovers of a killed swap are
recovered as it starts (:func:`recover_leftovers`).
Files get the permissions the umask allows (``0o666 & ~umask``), as ``open`` gives.
"""

from __future__ import annotations

import contextlib
import glob
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
from collections.abc import Callable

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory lock
    fcntl = None


class FolderError(Exception):
    """An output folder that cannot be written: its place cannot be made or written, or it is busy."""


class FolderBusy(FolderError):
    """Another process (or another writer in this one) is writing the same output folder."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _file_mode() -> int:
    return 0o666 & ~_umask()


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary name keeps ``path``'s extension (``suffix``), so writers that pick a format by
    extension (matplotlib, imageio) work unchanged.
    """
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    ext = suffix if suffix is not None else os.path.splitext(path)[1]
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=f".tmp{ext}", dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _file_mode())  # mkstemp makes 0600 files
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (flushed and fsynced before the rename)."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def write_json(path: str | os.PathLike, data) -> None:
    """``data`` as indented JSON, atomically; non-finite floats are rejected (use ``None``)."""
    write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n")


def real_folder(path: str | os.PathLike) -> str:
    """The folder ``path`` names, absolute, with every symlink resolved (its own and its parents'):
    what :func:`folder_lock` locks and :func:`replaced_folder` replaces, so that a symlink to a
    folder and the folder are one output folder, and the symlink itself is never replaced."""
    return os.path.realpath(os.fspath(path))


def _siblings(path: str, kind: str) -> list[str]:
    folder, name = os.path.split(path)
    return glob.glob(os.path.join(folder, f".{glob.escape(name)}.{kind}-*"))


def _to_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def recover_leftovers(path: str | os.PathLike) -> str | None:
    """Undo what a swap of :func:`replaced_folder` killed half-way left beside the folder ``path``
    (``.NAME.old-*``, ``.NAME.new-*``): a missing folder whose old copy survives is restored (a
    folder is renamed aside only once its replacement is complete, and the old copy is deleted only
    once the new one is in place, so the copy is whole); every other leftover is deleted. Returns
    one line saying what it did, or None when there was nothing. Call it under :func:`folder_lock`
    (it takes every leftover for a dead writer's)."""
    path = real_folder(path)
    old = sorted(_siblings(path, "old"), key=os.path.getmtime, reverse=True)
    restored = None
    if old and not os.path.exists(path):
        os.replace(old[0], path)
        restored, old = old[0], old[1:]
    removed = sorted(old + _siblings(path, "new"))
    for leftover in removed:
        shutil.rmtree(leftover, ignore_errors=True)
    if restored is None and not removed:
        return None
    said = [f"restored {path!r} from {os.path.basename(restored)!r}"] if restored else []
    if removed:
        names = ", ".join(os.path.basename(p) for p in removed)
        copies = "1 leftover copy" if len(removed) == 1 else f"{len(removed)} leftover copies"
        said.append(f"removed {copies} beside {'it' if restored else repr(path)} ({names})")
    return "note: " + "; ".join(said) + ", left by a run killed while replacing it"


@contextlib.contextmanager
def folder_lock(path: str | os.PathLike, say: Callable[[str], None] | None = _to_stderr):
    """Hold the one writer's lock of the output folder ``path`` for the block; yields the real folder.

    Any command that writes a folder of outputs takes it, with one call, around its whole run
    (checks of the folder's contents included, so that they hold while it writes)::

        with folder_lock(args.out):
            ...  # check the folder, run, write

    The lock belongs to the real folder (:func:`real_folder`): the same path, a symlink to it, or a
    second ``--resume`` of a run all contend for one lock. It is an advisory ``flock`` on
    ``.NAME.lock`` beside the real folder, a file that stays (deleting it would let two writers
    lock two different files); it dies with its process, so a killed run leaves no stale lock.
    Taking it in a process that holds it already is refused too. Once it is held, the leftovers of
    a killed swap are recovered (:func:`recover_leftovers`) and said in one line to ``say``
    (default: stderr; None: silently). Without ``fcntl`` (Windows) nothing is locked.

    :raises FolderBusy: another writer holds the lock.
    :raises FolderError: the folder's parent cannot be made, or the lock file written there
        (e.g. a path under ``/proc``).
    """
    real = real_folder(path)
    parent, name = os.path.split(real)
    lock = os.path.join(parent, f".{name}.lock")
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as exc:
        raise FolderError(f"cannot create the output folder {os.fspath(path)!r}: {exc.strerror}") from None
    try:
        fh = open(lock, "a+")
    except OSError as exc:
        raise FolderError(
            f"cannot write the output folder {os.fspath(path)!r}: no file can be made in {parent!r} ({exc.strerror})"
        ) from None
    with fh:
        if fcntl is not None:
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                shown = repr(os.fspath(path)) + (f" (that is, {real!r})" if real != os.path.abspath(path) else "")
                raise FolderBusy(f"another run is writing {shown}; wait for it to finish") from None
        note = recover_leftovers(real)
        if note is not None and say is not None:
            say(note)
        yield real


@contextlib.contextmanager
def _signals_deferred():
    """SIGINT and SIGTERM held back for the block and raised again as it ends, to the handlers in
    force before: the two renames of a swap are not parted by Ctrl-C, so an interrupted run leaves
    the old folder or the new one. Python runs signal handlers in the main thread only, so a block
    in another thread is never interrupted, and nothing needs holding there."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: caught.append(signum)) for s in _DEFERRED}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, signal.SIG_DFL if handler is None else handler)
        if caught:
            signal.raise_signal(caught[0])


_DEFERRED = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s is not None)


@contextlib.contextmanager
def replaced_folder(path: str | os.PathLike, say: Callable[[str], None] | None = _to_stderr):
    """Yield a fresh temporary folder beside ``path``; on success it replaces ``path`` whole.

    The old folder is renamed aside, the new one renamed in, then the old one
    deleted, with SIGINT and SIGTERM held back until that is done. If the block
    fails the old folder is untouched and the temporary one removed. ``path`` is
    the real folder (:func:`real_folder`): for a symlink, the folder it points
    to is replaced and the symlink stays. Leftovers of a killed run are recovered
    first (:func:`recover_leftovers`, said to ``say``). Call it under
    :func:`folder_lock`.
    """
    path = real_folder(path)
    folder, name = os.path.split(path)
    os.makedirs(folder, exist_ok=True)
    note = recover_leftovers(path)
    if note is not None and say is not None:
        say(note)
    tmp = tempfile.mkdtemp(prefix=f".{name}.new-", dir=folder)
    try:
        yield tmp
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700 folders
        with _signals_deferred():
            aside = None
            if os.path.exists(path):
                aside = tempfile.mkdtemp(prefix=f".{name}.old-", dir=folder)
                os.rmdir(aside)
                os.replace(path, aside)
            os.replace(tmp, path)
            if aside is not None:
                shutil.rmtree(aside, ignore_errors=True)
    finally:
        if os.path.exists(tmp):
            shutil.rmtree(tmp, ignore_errors=True)
