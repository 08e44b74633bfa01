import pytest

from pwtf.twin.fixtures import cached_gt_twin


@pytest.fixture(scope="session")
def spacebar_twin(tmp_path_factory):
    """(world.json, twin.json) of press_spacebar seed 0 (shared by the twin/sim/plan tests)."""
    return cached_gt_twin("press_spacebar", 0, tmp_path_factory)


@pytest.fixture(scope="session")
def cucumber_twin(tmp_path_factory):
    """(world.json, twin.json) of cucumber_basket seed 0."""
    return cached_gt_twin("cucumber_basket", 0, tmp_path_factory)
