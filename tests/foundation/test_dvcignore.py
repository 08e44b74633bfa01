"""Caches Python and numba write beside the code must not count as a stage's code dependency:
before .dvcignore listed them, `dvc status` called `splat` stale after numba cached its kernels in
pwtf/splat/__pycache__, although no source file had changed."""

from pathlib import Path

import pytest
from dvc.repo import Repo

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "cache_file",
    [
        "pwtf/splat/__pycache__/render.cpython-311.pyc",
        "pwtf/splat/__pycache__/render._get_numba_kernels.locals.bin_tiles-310.py311.nbi",
        "pwtf/splat/__pycache__/render._get_numba_kernels.locals.bin_tiles-310.py311.1.nbc",
        "stages/__pycache__/_stage.cpython-311.pyc",
    ],
)
def test_interpreter_caches_are_not_dependencies(cache_file):
    repo = Repo(str(ROOT))
    try:
        assert repo.dvcignore.is_ignored(repo.fs, str(ROOT / cache_file))
        # ... while the sources beside them are.
        assert not repo.dvcignore.is_ignored(repo.fs, str(ROOT / "pwtf/splat/render.py"))
    finally:
        repo.close()
