"""``behavior.target_value_every``: DreamerV2's target value, the copy the lambda-returns bootstrap from."""

import pytest
import torch

from minco_cli.trainer.agent import Agent


def agent_with(tiny_config, **overrides) -> Agent:
    torch.manual_seed(0)
    return Agent(tiny_config("minco", **overrides), 2, torch.device("cpu"))


def shift_parameters(module: torch.nn.Module, amount: float) -> None:
    with torch.no_grad():
        for parameter in module.parameters():
            parameter.add_(amount)


def set_output_bias(module: torch.nn.Module, value: float) -> None:
    with torch.no_grad():
        module.net[-1].bias.fill_(value)


def imagined(agent: Agent, start) -> tuple[torch.Tensor, torch.Tensor]:
    """The actor loss and returns of one imagination, its action samples drawn from a fixed seed."""
    torch.manual_seed(1)
    model = agent.world_model
    imagination = agent.behavior.actor_loss(model, model.model_parameters(), start)
    return imagination.actor_loss.detach(), imagination.returns.detach()


@pytest.mark.parametrize("actor_gradient", ["dynamics", "reinforce"])
def test_the_actor_reads_the_target_copy_and_not_the_value_being_trained(tiny_config, make_batch, actor_gradient):
    agent = agent_with(tiny_config, **{"behavior.target_value_every": 100, "behavior.actor_gradient": actor_gradient})
    output = agent.world_model.losses(make_batch(), agent_step=0)
    start = agent.world_model.imagination_start(output)
    loss, returns = imagined(agent, start)

    shift_parameters(agent.behavior.value, 0.5)  # the trained value moves: the actor's targets do not
    moved_value_loss, moved_value_returns = imagined(agent, start)
    torch.testing.assert_close(moved_value_returns, returns)
    torch.testing.assert_close(moved_value_loss, loss)

    shift_parameters(agent.behavior.target_value, 0.5)  # the copy moves: they do
    _, moved_target_returns = imagined(agent, start)
    assert not torch.allclose(moved_target_returns, returns)


def test_without_it_the_actor_reads_the_value_being_trained(tiny_config, make_batch):
    agent = agent_with(tiny_config)
    assert agent.behavior.target_value is None
    output = agent.world_model.losses(make_batch(), agent_step=0)
    start = agent.world_model.imagination_start(output)
    _, returns = imagined(agent, start)
    shift_parameters(agent.behavior.value, 0.5)
    _, moved_value_returns = imagined(agent, start)
    assert not torch.allclose(moved_value_returns, returns)


def test_the_copy_starts_as_the_value_and_becomes_it_every_n_value_steps(tiny_config):
    behavior = agent_with(tiny_config, **{"behavior.target_value_every": 3}).behavior
    for value_parameter, target_parameter in zip(behavior.value.parameters(), behavior.target_value.parameters(), strict=True):
        torch.testing.assert_close(target_parameter, value_parameter)
        assert not target_parameter.requires_grad
    target_ids = {id(parameter) for parameter in behavior.target_value.parameters()}
    assert not target_ids & {id(parameter) for parameter in behavior.critic_parameters()}

    set_output_bias(behavior.value, 2.0)
    for _ in range(2):
        behavior.update_value_copies()
        assert behavior.target_value.net[-1].bias.item() != pytest.approx(2.0)
    behavior.update_value_copies()  # the third value step
    for value_parameter, target_parameter in zip(behavior.value.parameters(), behavior.target_value.parameters(), strict=True):
        torch.testing.assert_close(target_parameter, value_parameter)


def test_a_resumed_agent_refreshes_the_copy_on_the_same_value_step(tiny_config):
    first = agent_with(tiny_config, **{"behavior.target_value_every": 3})
    first.behavior.update_value_copies()
    first.behavior.update_value_copies()
    resumed = agent_with(tiny_config, **{"behavior.target_value_every": 3})
    resumed.load_state_dict(first.state_dict())
    set_output_bias(resumed.behavior.value, 2.0)
    resumed.behavior.update_value_copies()  # the third value step of the run
    assert resumed.behavior.target_value.net[-1].bias.item() == pytest.approx(2.0)


def test_the_default_is_the_authors_and_leaves_config_json_and_checkpoints_as_they_were(tiny_config):
    config = tiny_config("minco")
    assert config.behavior.target_value_every is None
    assert "target_value_every" not in config.to_dict()["behavior"]
    assert tiny_config("minco", **{"behavior.target_value_every": 100}).to_dict()["behavior"]["target_value_every"] == 100
    keys = agent_with(tiny_config).state_dict().keys()
    assert not [key for key in keys if "target_value" in key or "value_steps" in key]
