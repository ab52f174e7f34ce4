"""PPO epochs: disjoint minibatches by index permutation of the flat batch."""

import pytest
import torch

from codriver.training.on_policy import minibatch_indices


@pytest.mark.parametrize("frames, size", [(64, 16), (70, 16), (16, 16)])
def test_an_epoch_is_disjoint_minibatches_of_the_flat_batch(frames, size):
    torch.manual_seed(0)
    index = minibatch_indices(frames, size)
    assert index.shape == (frames // size, size)
    flat = index.reshape(-1)
    assert flat.unique().numel() == flat.numel()  # no frame twice in one epoch
    assert int(flat.min()) >= 0 and int(flat.max()) < frames
    assert not torch.equal(minibatch_indices(frames, size), index)  # each epoch a new permutation


def test_every_frame_is_used_when_the_minibatch_divides_the_batch():
    assert sorted(minibatch_indices(48, 12).reshape(-1).tolist()) == list(range(48))
