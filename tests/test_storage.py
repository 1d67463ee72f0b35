"""The rollout storage that gathers each update's minibatches once (runners/storage.py)."""

import pytest
import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from legged_fault.runners.storage import ShuffledStorage


def _filled(cls, steps: int = 5, envs: int = 7) -> RolloutStorage:
    """A storage of random transitions (35 samples: 4 minibatches of 8 leave 3 out, as rsl-rl does)."""
    gen = torch.Generator().manual_seed(3)
    obs = TensorDict({"policy": torch.zeros(envs, 6), "privileged": torch.zeros(envs, 9)}, batch_size=[envs])
    storage = cls("rl", envs, steps, obs, [4])
    for key in storage.observations.keys():
        storage.observations[key].copy_(torch.randn(storage.observations[key].shape, generator=gen))
    for name in ("actions", "values", "returns", "advantages", "actions_log_prob"):
        getattr(storage, name).copy_(torch.randn(getattr(storage, name).shape, generator=gen))
    storage.distribution_params = tuple(torch.randn(steps, envs, 4, generator=gen) for _ in range(2))
    return storage


def _fields(batch: RolloutStorage.Batch) -> list[torch.Tensor]:
    return [*batch.observations.values(), batch.actions, batch.values, batch.advantages, batch.returns,
            batch.old_actions_log_prob, *batch.old_distribution_params]


def test_the_minibatches_are_rsl_rls_own_from_the_same_draw():
    """Same seed, same samples in the same order, every epoch, every field: only the gather differs."""
    torch.manual_seed(11)
    theirs = [_fields(b) for b in _filled(RolloutStorage).mini_batch_generator(4, 3)]
    torch.manual_seed(11)
    ours = [_fields(b) for b in ShuffledStorage.adopt(_filled(RolloutStorage)).mini_batch_generator(4, 3)]
    assert len(ours) == len(theirs) == 12
    for a, b in zip(ours, theirs, strict=True):
        assert [x.shape for x in a] == [x.shape for x in b] and a[0].shape[0] == 8
        for x, y in zip(a, b, strict=True):
            assert torch.equal(x, y)
    # a permutation, not a copy in storage order: the first minibatch is not the first 8 samples
    stored = _filled(RolloutStorage).observations["policy"].flatten(0, 1)
    assert not torch.equal(ours[0][0], stored[:8])


def test_adopting_keeps_the_buffers_and_distillation_storage_is_refused():
    storage = _filled(RolloutStorage)
    actions = storage.actions
    adopted = ShuffledStorage.adopt(storage)
    assert isinstance(adopted, ShuffledStorage) and adopted.actions is actions
    adopted.training_type = "distillation"
    with pytest.raises(ValueError, match="reinforcement learning"):
        next(adopted.mini_batch_generator(4, 1))
