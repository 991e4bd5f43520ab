import numpy as np
import pytest

from scenes.room import EXAMPLES, load_room


@pytest.fixture
def rng():
    return np.random.default_rng(20261215)


@pytest.fixture
def paper_room():
    return load_room(EXAMPLES / "paper-room.toml")
