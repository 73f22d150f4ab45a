"""The guard against stale compiled kernels (numba checks only the file of the kernel it loads)."""

from __future__ import annotations

import os

from vs_formation_env._jit import SOURCE_DIGEST_FILE, drop_stale_cache


def _cache_files(pkg):
    return sorted(n for n in os.listdir(pkg / "__pycache__") if n.endswith((".nbi", ".nbc")))


def _compile(pkg):  # what numba leaves behind after compiling a kernel of kernels.py
    for name in ("kernels.step-10.py311.nbi", "kernels.step-10.py311.1.nbc"):
        (pkg / "__pycache__" / name).write_bytes(b"compiled")


def test_cached_kernels_go_when_a_module_with_kernels_changes(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "__pycache__").mkdir(parents=True)
    (pkg / "kernels.py").write_text("@jit\ndef step(x):\n    return x\n")
    (pkg / "faces.py").write_text("def step(x):\n    return x\n")
    (pkg / "__pycache__" / "faces.cpython-311.pyc").write_bytes(b"bytecode")
    _compile(pkg)
    assert drop_stale_cache(str(pkg))  # no digest yet: nothing is known to be fresh
    assert _cache_files(pkg) == [] and (pkg / "__pycache__" / "faces.cpython-311.pyc").exists()
    assert (pkg / "__pycache__" / SOURCE_DIGEST_FILE).exists()
    _compile(pkg)
    assert not drop_stale_cache(str(pkg)) and len(_cache_files(pkg)) == 2  # same sources: kept
    (pkg / "faces.py").write_text("def step(x):\n    return 2 * x\n")  # no kernel in it
    assert not drop_stale_cache(str(pkg)) and len(_cache_files(pkg)) == 2
    (pkg / "kernels.py").write_text("@jit\ndef step(x):\n    return 2 * x\n")
    assert drop_stale_cache(str(pkg)) and _cache_files(pkg) == []
    _compile(pkg)
    (pkg / "helpers.py").write_text("@jit\ndef helper(x):\n    return x\n")  # a new module of kernels
    assert drop_stale_cache(str(pkg)) and _cache_files(pkg) == []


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
