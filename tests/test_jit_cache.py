"""The guard against stale compiled kernels (numba checks only the file of the kernel it loads)."""

from __future__ import annotations

import os

from vs_formation_env._jit import SOURCE_DIGEST_FILE, cache_dirs, drop_stale_cache


def _cache_files(cache):
    return sorted(n for n in os.listdir(cache) if n.endswith((".nbi", ".nbc")))


def _compile(cache):  # what numba leaves behind after compiling a kernel of kernels.py
    os.makedirs(cache, exist_ok=True)
    for name in ("kernels.step-10.py311.nbi", "kernels.step-10.py311.1.nbc"):
        (cache / name).write_bytes(b"compiled")


def _package(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "kernels.py").write_text("from .consts import K\n@jit\ndef step(x):\n    return x + K\n")
    (pkg / "consts.py").write_text("K = 1\n")
    return pkg, pkg / "__pycache__"


def test_cached_kernels_go_when_any_module_changes(tmp_path):
    pkg, cache = _package(tmp_path)
    (cache / "faces.cpython-311.pyc").write_bytes(b"bytecode")
    _compile(cache)
    assert drop_stale_cache(str(pkg))  # no digest yet: nothing is known to be fresh
    assert _cache_files(cache) == [] and (cache / "faces.cpython-311.pyc").exists()
    assert (cache / SOURCE_DIGEST_FILE).exists()
    _compile(cache)
    assert not drop_stale_cache(str(pkg)) and len(_cache_files(cache)) == 2  # same sources: kept
    (pkg / "consts.py").write_text("K = 2\n")  # no kernel in it, but the kernels compile K in
    assert drop_stale_cache(str(pkg)) and _cache_files(cache) == []
    _compile(cache)
    (pkg / "helpers.py").write_text("@jit\ndef helper(x):\n    return x\n")  # a new module
    assert drop_stale_cache(str(pkg)) and _cache_files(cache) == []


def test_every_cache_of_the_package_is_guarded(tmp_path, monkeypatch):
    """The package's __pycache__ and, under NUMBA_CACHE_DIR, the folder numba names after it."""
    import numba

    pkg, cache = _package(tmp_path)
    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path / "elsewhere"))
    dirs = cache_dirs(str(pkg))
    assert dirs[0] == str(cache) and dirs[1].startswith(str(tmp_path / "elsewhere" / "pkg_"))
    for d in dirs:
        _compile(tmp_path / d)
    assert drop_stale_cache(str(pkg))
    assert all(_cache_files(d) == [] and os.path.exists(os.path.join(d, SOURCE_DIGEST_FILE)) for d in dirs)


def test_odd_entries_neither_break_the_import_nor_go(tmp_path):
    """A dangling link named like a module (an editor's lock file), a folder named like one, and a
    folder named like a cache file in the cache."""
    pkg, cache = _package(tmp_path)
    os.symlink("user@host.4242:1734000000", pkg / ".#kernels.py")
    (pkg / "folder.py").mkdir()
    (cache / "odd.nbi").mkdir()
    _compile(cache)
    assert drop_stale_cache(str(pkg)) and _cache_files(cache) == ["odd.nbi"]
    assert (cache / SOURCE_DIGEST_FILE).exists()  # so the next import keeps what is compiled then
    _compile(cache)
    assert not drop_stale_cache(str(pkg))


def test_a_cache_it_cannot_write_is_left_alone(tmp_path):
    """No exception and no change where the cache cannot be written (here ``__pycache__`` is a file,
    which stops root too)."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "kernels.py").write_text("@jit\ndef step(x):\n    return x\n")
    (pkg / "__pycache__").write_bytes(b"not a directory")
    assert not drop_stale_cache(str(pkg))
    assert (pkg / "__pycache__").read_bytes() == b"not a directory"


def test_the_package_is_guarded():
    import vs_formation_env

    pkg = os.path.dirname(vs_formation_env.__file__)
    assert not drop_stale_cache(pkg)  # the import already brought the digest up to date
    assert os.path.exists(os.path.join(pkg, "__pycache__", SOURCE_DIGEST_FILE))
