import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

import seg_scene  # noqa: E402


@pytest.fixture(scope="session")
def cucumber_scene(tmp_path_factory):
    """cucumber_basket seed 0: ground-truth world, TSDF mesh of true depth, cameras (~25 s)."""
    return seg_scene.cached_scene(tmp_path_factory)
