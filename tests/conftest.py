import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    """Small networks run fastest (and least noisily) on one thread on the 2-core machines."""
    torch.set_num_threads(1)
    yield
