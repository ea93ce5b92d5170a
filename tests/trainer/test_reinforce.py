"""``behavior.actor_gradient: reinforce``: DreamerV2's likelihood-ratio actor gradient."""

import pytest
import torch
from torch.distributions import Normal, TransformedDistribution
from torch.distributions.transforms import TanhTransform

from minco_cli.trainer import losses as L
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.config import config_from_dict
from minco_cli.trainer.networks import Actor


def test_the_reinforce_loss_weighs_log_probabilities_by_the_detached_advantage():
    log_prob = torch.tensor([[-1.0, -0.5]], requires_grad=True)
    returns = torch.tensor([[3.0, 1.0]], requires_grad=True)
    baseline = torch.tensor([[1.0, 2.0]], requires_grad=True)
    entropy = torch.tensor([[0.5, 0.3]])
    loss = L.reinforce_actor_loss(log_prob, returns, baseline, entropy, 0.1)
    # advantages 2 and -1: -(-1 * 2 + -0.5 * -1) / 2 - 0.1 * 0.4
    assert loss.item() == pytest.approx(0.75 - 0.04)
    loss.backward()
    assert log_prob.grad.tolist() == [[-1.0, 0.5]]
    assert returns.grad is None and baseline.grad is None


def test_the_actor_log_prob_is_the_tanh_gaussian_density():
    torch.manual_seed(0)
    mean, std = torch.randn(6, 2), torch.rand(6, 2) + 0.2
    action = torch.rand(6, 2) * 1.8 - 0.9
    reference = TransformedDistribution(Normal(mean, std), [TanhTransform()]).log_prob(action).sum(-1)
    actor = Actor(4, 8, 2)
    assert torch.allclose(actor.log_prob(mean, std, action), reference, atol=1e-5)


def test_reinforce_moves_the_policy_toward_actions_with_a_positive_advantage():
    torch.manual_seed(0)
    actor = Actor(3, 16, 1)
    optimizer = torch.optim.Adam(actor.parameters(), 1e-3)
    latent = torch.randn(256, 3)
    for _ in range(60):
        mean, std = actor.gaussian(latent)
        with torch.no_grad():
            action = actor.sample(latent)
        advantage = torch.where(action[..., 0] > 0, 1.0, -1.0)
        loss = L.reinforce_actor_loss(actor.log_prob(mean, std, action), advantage, torch.zeros_like(advantage), torch.zeros(1), 0.0)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert actor.gaussian(latent)[0].mean().item() > 0.5


# iso-dream-rollout: its policy also reads a window of the noncontrollable branch, at the start too
@pytest.mark.parametrize(
    "method, overrides",
    [("minco", {}), ("iso-dream-rollout", {"iso_dream.background_frames": 2, "iso_dream.teacher_forced_steps": 3})],
)
def test_reinforce_trains_the_actor_without_a_graph_through_the_rollout(tiny_config, make_batch, method, overrides):
    torch.manual_seed(0)
    config = tiny_config(method, **{"behavior.actor_gradient": "reinforce", **overrides})
    agent = Agent(config, 2, torch.device("cpu"))
    model = agent.world_model
    output = model.losses(make_batch(), agent_step=0)
    imagination = agent.behavior.actor_loss(model, model.model_parameters(), model.imagination_start(output))
    assert not imagination.latent.requires_grad  # dynamics backpropagation would need this graph
    imagination.actor_loss.backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in agent.behavior.actor.parameters())
    assert all(p.grad is None for p in model.parameters())
    metrics = agent.train_step(make_batch(), agent_step=0)
    assert torch.isfinite(torch.tensor(metrics["loss/actor"]))


def test_the_default_actor_gradient_is_the_authors_and_stays_out_of_config_json(tiny_config):
    config = tiny_config("minco")
    assert config.behavior.actor_gradient == "dynamics"
    assert "actor_gradient" not in config.to_dict()["behavior"]
    assert config_from_dict(config.to_dict()).behavior.actor_gradient == "dynamics"
    reinforce = tiny_config("minco", **{"behavior.actor_gradient": "reinforce"})
    assert reinforce.to_dict()["behavior"]["actor_gradient"] == "reinforce"
