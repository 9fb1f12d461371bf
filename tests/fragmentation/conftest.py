"""Shared fixtures: a small synthetic grid database, an off-grid test set and models trained on them."""
import pytest

from fragmentation import train_model
from fragmentation.dataset import from_frame
from fragmentation.synthetic import grid_inputs, offgrid_inputs, synthetic_frame
from fragmentation.schema import INPUTS

SMALL_LEVELS = dict(zip(INPUTS, (2, 2, 2, 2, 3, 3, 3)))   # 432 impacts over Table 5-2's ranges


@pytest.fixture(scope="session")
def grid_ds():
    return from_frame(synthetic_frame(grid_inputs(SMALL_LEVELS), seed=0))


@pytest.fixture(scope="session")
def test_ds():
    return from_frame(synthetic_frame(offgrid_inputs(40, seed=1), seed=1))


@pytest.fixture(scope="session")
def models(grid_ds):
    return {"nn": train_model(grid_ds, "nn", sizes=(10,), seed=0),
            "interp": train_model(grid_ds, "interp"),
            "resample": train_model(grid_ds, "resample")}
