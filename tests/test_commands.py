import pytest
import torch

from legged_fault.config import ConfigError
from legged_fault.envs.commands import CommandCfg, VelocityCommands


def draw(cfg: CommandCfg, n: int = 4000) -> torch.Tensor:
    commands = VelocityCommands(cfg, n, torch.device("cpu"), torch.Generator().manual_seed(0))
    commands.resample(torch.arange(n))
    return commands.command


def straight(cmd: torch.Tensor) -> torch.Tensor:
    return (cmd[:, 1] == 0) & (cmd[:, 2] == 0)


def test_commands_fill_the_box_by_default():
    cmd = draw(CommandCfg())
    assert not straight(cmd).any()
    for i in range(3):  # vx, vy, yaw each fill [-1, 1]
        assert -1 <= cmd[:, i].min() < -0.95 and 0.95 < cmd[:, i].max() <= 1


def test_forward_share_walks_straight_ahead_that_share_of_the_time():
    cmd = draw(CommandCfg(forward_share=0.5))
    ahead = straight(cmd)
    assert abs(ahead.float().mean().item() - 0.5) < 0.03
    vx = cmd[ahead, 0]
    assert vx.min() >= 0 and vx.max() > 0.95 and vx.max() <= 1.0
    assert ((vx == 0) | (vx >= 0.2)).all()  # slower than min_lin_speed stands still
    assert abs((vx >= 0.8).float().mean().item() - 0.2) < 0.04  # U(0, 1)
    assert (cmd[~ahead, 0] < 0).any()  # the rest still walk backwards too
    assert straight(draw(CommandCfg(forward_share=1.0))).all()


def test_forward_share_zero_draws_as_before():
    """Share 0 takes one uniform triple per env and nothing more from the generator (seeded runs keep
    their sequence of commands, faults and pushes)."""
    gen = torch.Generator().manual_seed(3)
    commands = VelocityCommands(CommandCfg(), 64, torch.device("cpu"), gen)
    commands.resample(torch.arange(64))
    reference = torch.Generator().manual_seed(3)
    expected = 2 * torch.rand(64, 3, generator=reference) - 1
    expected[expected[:, :2].norm(dim=1) < 0.2, :2] = 0.0
    assert torch.allclose(commands.command, expected)
    assert torch.equal(gen.get_state(), reference.get_state())


@pytest.mark.parametrize("kwargs, message", [
    ({"forward_share": 1.5}, r"commands.forward_share must be in \[0, 1\], got 1.5"),
    ({"forward_share": 0.5, "lin_vel_x": (-1.0, 0.0)}, r"needs commands.lin_vel_x max > 0"),
])
def test_forward_share_bad_input(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        CommandCfg(**kwargs)
