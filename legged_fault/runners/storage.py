"""rsl-rl's rollout storage with each update's minibatches gathered once, not once per epoch.

rsl-rl-lib 5.5.1 draws one permutation per update and cuts the same minibatches from it in every
epoch, gathering each anew by advanced indexing (`x[idx]`), which on a CPU copies row by row at a
fraction of `index_select`'s pace (a 6144-row minibatch of the 225-column history: 1.5 ms against
0.22 on the 2-core development machine). Here the flattened storage is put in the permutation's
order once, by `index_select`, and each minibatch is a slice of it: the same samples in the same
order from the same random draw. With a `mirror` (MirrorPPO's symmetry augmentation), each
minibatch is also joined to its mirror images once per update, as `augmented_observations`:
rsl-rl mirrors every minibatch anew in every epoch, and the estimator's steps did once more,
which for the ftnet variant's 50-frame history cost an eighth of an update. The tensors are
shared by the epochs, so an update must not write into a batch's tensors in place (rsl-rl's PPO
and ours rebind them instead).
"""

from __future__ import annotations

from collections.abc import Callable, Generator

import torch
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict


class ShuffledStorage(RolloutStorage):
    mirror: Callable[[TensorDict], TensorDict] | None = None  # observations -> their mirror images

    @classmethod
    def adopt(cls, storage: RolloutStorage) -> ShuffledStorage:
        """The storage rsl-rl's `PPO.construct_algorithm` built (it names the class inline), buffers kept."""
        storage.__class__ = cls
        return storage

    def mini_batch_generator(self, num_mini_batches: int,
                             num_epochs: int = 8) -> Generator[RolloutStorage.Batch, None, None]:
        if self.training_type != "rl":
            raise ValueError("mini_batch_generator is for reinforcement learning storage")
        size = (self.num_envs * self.num_transitions_per_env) // num_mini_batches
        # the draw rsl-rl makes, so that a seed gives the same minibatches with either storage
        order = torch.randperm(num_mini_batches * size, requires_grad=False, device=self.device)

        def gathered(x: torch.Tensor) -> torch.Tensor:
            return x.flatten(0, 1).index_select(0, order)

        observations = self.observations.flatten(0, 1).apply(lambda x: x.index_select(0, order), batch_size=order.shape)
        actions, values, returns = gathered(self.actions), gathered(self.values), gathered(self.returns)
        log_prob, advantages = gathered(self.actions_log_prob), gathered(self.advantages)
        distribution = tuple(gathered(p) for p in self.distribution_params)
        cuts = [slice(i * size, (i + 1) * size) for i in range(num_mini_batches)]
        # one observation batch object per minibatch for every epoch: the actor may hold its
        # estimates by batch (EstimatorActor.holding_estimates)
        parts = [observations[rows] for rows in cuts]
        augmented = None
        if self.mirror is not None:
            mirrored = self.mirror(observations)
            augmented = [torch.cat([part, mirrored[rows]]) for part, rows in zip(parts, cuts)]
            del mirrored
        for _ in range(num_epochs):
            for i, rows in enumerate(cuts):
                batch = RolloutStorage.Batch(
                    observations=parts[i], actions=actions[rows], values=values[rows],
                    advantages=advantages[rows], returns=returns[rows], old_actions_log_prob=log_prob[rows],
                    old_distribution_params=tuple(p[rows] for p in distribution),
                )
                if augmented is not None:
                    batch.augmented_observations = augmented[i]  # [minibatch; its mirror images]
                yield batch
