"""``behavior.actor_value_gradient``: whether the actor's lambda-returns backpropagate through the value's input."""

import pytest
import torch

from minco_cli.trainer.agent import Agent


@pytest.mark.parametrize("setting, reaches_actor", [("through", True), ("detached", False)])
def test_with_constant_rewards_only_the_values_input_can_move_the_actor(tiny_config, make_batch, setting, reaches_actor):
    torch.manual_seed(0)
    config = tiny_config("minco", **{"behavior.actor_value_gradient": setting, "behavior.action_entropy_scale": 0.0})
    agent = Agent(config, 2, torch.device("cpu"))
    model = agent.world_model
    with torch.no_grad():  # a reward head that predicts 0 everywhere: no reward gradient reaches the actions
        for parameter in model.reward_head.parameters():
            parameter.zero_()
    output = model.losses(make_batch(), agent_step=0)
    imagination = agent.behavior.actor_loss(model, model.model_parameters(), model.imagination_start(output))
    imagination.actor_loss.backward()
    gradient = sum(float(p.grad.abs().sum()) for p in agent.behavior.actor.parameters() if p.grad is not None)
    assert (gradient > 0) == reaches_actor
    assert all(p.grad is None for p in agent.behavior.value.parameters())


def test_the_default_is_the_authors_and_stays_out_of_config_json(tiny_config):
    config = tiny_config("minco")
    assert config.behavior.actor_value_gradient == "through"
    assert "actor_value_gradient" not in config.to_dict()["behavior"]
    assert tiny_config("minco", **{"behavior.actor_value_gradient": "detached"}).to_dict()["behavior"]["actor_value_gradient"] == "detached"
