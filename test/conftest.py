"""Fixtures shared across test files."""

import pytest

from netgen import signalised_grid


@pytest.fixture(scope="session")
def grid(tmp_path_factory):
    """RoadIndex of a small signalised grid (see netgen.signalised_grid)."""
    from gp3_ros.rules.road_index import RoadIndex

    return RoadIndex.from_net(signalised_grid(tmp_path_factory.mktemp("nets")))
