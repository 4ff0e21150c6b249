"""numba's cache folder keyed by the package's sources (rmpbench.jit_cache): an edit of any
source file, such as a helper another file inlines, leads to a new folder, never to stale
machine code; the same sources find the same folder in every process."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import rmpbench
from rmpbench.jit_cache import PREFIX, keyed_cache_dir, sources_digest

PACKAGE = Path(rmpbench.__file__).resolve().parent


def test_an_edit_of_any_source_changes_the_digest_and_a_revert_restores_it(tmp_path):
    copy = tmp_path / "rmpbench"
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns("__pycache__", "_data"))
    assert sources_digest(copy) == sources_digest(PACKAGE)
    helper = copy / "compiled" / "bundles.py"  # inlined into every closed loop
    text = helper.read_text()
    helper.write_text(text + "\n# an edit\n")
    assert sources_digest(copy) != sources_digest(PACKAGE)
    helper.write_text(text)
    assert sources_digest(copy) == sources_digest(PACKAGE)
    (copy / "compiled" / "bundles.py").rename(copy / "compiled" / "moved.py")  # same bytes
    assert sources_digest(copy) != sources_digest(PACKAGE)


def test_the_keyed_folder_is_found_again_not_nested(tmp_path):
    folder = keyed_cache_dir(tmp_path, "abc")
    assert folder == tmp_path / f"{PREFIX}abc"
    assert keyed_cache_dir(folder, "abc") == folder
    assert keyed_cache_dir(folder, "abd") == folder / f"{PREFIX}abd"


def _cache_dir_of_a_child(env: dict) -> str:
    code = "import rmpbench, numba; print(numba.config.CACHE_DIR)"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_numba_caches_under_the_sources_folder_in_every_process(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    first = _cache_dir_of_a_child(env)
    assert first == str(tmp_path / f"{PREFIX}{sources_digest(PACKAGE)}")
    # a process handed its parent's keyed folder (a worker, a test's child) keeps it
    assert _cache_dir_of_a_child(dict(env, NUMBA_CACHE_DIR=first)) == first
    # numba imported before rmpbench: its config is pointed at the folder all the same
    code = "import numba, rmpbench; print(numba.config.CACHE_DIR)"
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert done.stdout.strip() == first, done.stderr


_EVERY_CACHED_FUNCTION = """
import importlib, pkgutil, sys
import numba, rmpbench
from numba.core.caching import NullCache
from numba.core.dispatcher import Dispatcher
for info in pkgutil.walk_packages(rmpbench.__path__, "rmpbench."):
    if not info.name.endswith("__main__"):
        importlib.import_module(info.name)
for name, module in sorted(sys.modules.items()):
    if name.split(".")[0] == "rmpbench":
        for value in vars(module).values():
            cache = getattr(value, "_cache", None)
            if isinstance(value, Dispatcher) and not isinstance(cache, NullCache):
                print(value.py_func.__module__, value.py_func.__name__, cache._cache_path)
"""


def test_every_cached_kernel_of_the_package_caches_under_the_keyed_folder(tmp_path):
    # numba fixes a cached function's folder when its module is imported: a module
    # imported by rmpbench/__init__.py before the folder is keyed would cache beside its
    # source (__pycache__), where an edit of a helper it inlines is not seen
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    run = [sys.executable, "-c", _EVERY_CACHED_FUNCTION]
    done = subprocess.run(run, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    rows = [line.split(" ", 2) for line in done.stdout.splitlines()]
    assert len(rows) > 50  # the package's cached kernels were found (kkt's among them)
    assert any(module == "rmpbench.kkt" for module, _, _ in rows)
    folder = str(tmp_path / f"{PREFIX}{sources_digest(PACKAGE)}")
    elsewhere = [row for row in rows if not row[2].startswith(folder + os.sep)]
    assert not elsewhere, elsewhere
