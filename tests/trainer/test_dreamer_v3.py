"""The DreamerV3 backbone parts (the ``dreamer_v3`` section): discrete latents, symlog two-hot heads,
the bounded Gaussian actor and the slow value.

Return normalisation, the other part, is tested with HRSSM (``test_hrssm.py``), the preset that uses them all.
"""

import math

import pytest
import torch

from minco_cli.trainer import losses as L
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.config import ConfigError
from minco_cli.trainer.networks import Actor, BoundedNormalActor, ScalarHead, TwoHotHead
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.rssm import RSSM, Categorical, unimix_log_probabilities
from minco_cli.trainer.world_model import WorldModel

# ---- discrete latents ------------------------------------------------------------------------


def test_unimix_mixes_one_percent_of_the_uniform_distribution_in():
    logits = torch.tensor([[0.0, math.log(3.0)]])  # softmax: 1/4, 3/4
    mixed = unimix_log_probabilities(logits, 0.01).exp()
    torch.testing.assert_close(mixed, torch.tensor([[0.99 * 0.25 + 0.005, 0.99 * 0.75 + 0.005]]))


def test_categorical_kl_is_summed_over_the_variables():
    posterior = Categorical(torch.tensor([[[0.5, 0.5], [0.9, 0.1]]]).log())
    prior = Categorical(torch.tensor([[[0.25, 0.75], [0.5, 0.5]]]).log())
    by_hand = 0.5 * math.log(0.5 / 0.25) + 0.5 * math.log(0.5 / 0.75) + 0.9 * math.log(0.9 / 0.5) + 0.1 * math.log(0.1 / 0.5)
    assert L.categorical_kl(posterior, prior).item() == pytest.approx(by_hand)
    assert L.latent_kl(posterior, prior).item() == pytest.approx(by_hand)
    assert L.latent_kl(posterior, posterior).item() == pytest.approx(0.0, abs=1e-7)


def test_categorical_samples_are_one_hot_with_the_probabilities_gradient():
    torch.manual_seed(0)
    logits = torch.randn(5, 3, 4, requires_grad=True)  # 5 samples of 3 variables of 4 classes
    sample = Categorical(logits.log_softmax(-1)).sample()
    assert sample.shape == (5, 12)
    # one-hot up to float rounding (the straight-through term adds p - p)
    one_hot = sample.detach().reshape(5, 3, 4)
    torch.testing.assert_close(one_hot, one_hot.round(), rtol=0, atol=1e-6)
    torch.testing.assert_close(one_hot.round().sum(-1), torch.ones(5, 3))
    weights = torch.randn(5, 12)
    (sample * weights).sum().backward()
    expected = logits.detach().clone().requires_grad_(True)
    (expected.softmax(-1).flatten(-2) * weights).sum().backward()
    torch.testing.assert_close(logits.grad, expected.grad)


def test_a_discrete_rssm_filters_one_hot_states():
    torch.manual_seed(0)
    rssm = RSSM(action_dim=2, embedding_size=16, belief_size=8, state_size=3, hidden_size=8, classes=4)
    assert (rssm.stochastic_size, rssm.latent_size) == (12, 20)
    rollout = rssm.observe(torch.randn(5, 2, 16), torch.randn(5, 2, 2))
    assert rollout.state.shape == (5, 2, 12) and rollout.latent.shape == (5, 2, 20)
    one_hot = rollout.state.detach().reshape(5, 2, 3, 4)
    torch.testing.assert_close(one_hot, one_hot.round(), rtol=0, atol=1e-6)
    torch.testing.assert_close(one_hot.round().sum(-1), torch.ones(5, 2, 3))
    assert isinstance(rollout.prior, Categorical) and rollout.prior.log_probabilities.shape == (5, 2, 3, 4)
    # every class keeps at least the unimix share
    assert rollout.prior.log_probabilities.exp().min().item() >= 0.01 / 4 - 1e-7


# ---- symlog two-hot heads -----------------------------------------------------------------------


def test_symlog_and_symexp_are_inverse():
    values = torch.tensor([-1000.0, -2.0, -0.5, 0.0, 0.5, 3.0, 1e4])
    torch.testing.assert_close(L.symexp(L.symlog(values)), values)
    assert L.symlog(torch.tensor([math.e - 1.0, 1.0 - math.e])).tolist() == pytest.approx([1.0, -1.0])


def test_two_hot_splits_the_weight_between_the_two_nearest_bins():
    bins = torch.tensor([-1.0, 0.0, 1.0, 2.0])
    encoding = L.two_hot(torch.tensor([0.25, 2.0, -5.0, 1.0]), bins)
    expected = torch.tensor(
        [
            [0.0, 0.75, 0.25, 0.0],  # between 0 and 1, a quarter of the way
            [0.0, 0.0, 0.0, 1.0],  # on the last bin
            [1.0, 0.0, 0.0, 0.0],  # below the bins: clipped to the first
            [0.0, 0.0, 1.0, 0.0],  # on an inner bin
        ]
    )
    torch.testing.assert_close(encoding, expected)
    torch.testing.assert_close((encoding * bins).sum(-1), torch.tensor([0.25, 2.0, -1.0, 1.0]))


def test_two_hot_nll_is_the_cross_entropy_with_the_symlog_target():
    bins = torch.tensor([0.0, 1.0, 2.0])
    logits = torch.tensor([[0.0, math.log(2.0), math.log(5.0)]])  # probabilities 1/8, 2/8, 5/8
    target = torch.tensor([math.e**1.5 - 1.0])  # symlog: 1.5, half on bins 1 and 2
    by_hand = -(0.5 * math.log(2 / 8) + 0.5 * math.log(5 / 8))
    assert L.two_hot_symlog_nll(logits, target, bins).item() == pytest.approx(by_hand, rel=1e-5)
    mask = torch.tensor([0.0])
    assert L.two_hot_reward_loss(logits, target, mask, bins).item() == 0.0


def test_a_two_hot_head_starts_at_zero_and_reads_symexp_of_its_expectation():
    torch.manual_seed(0)
    head = TwoHotHead(latent_size=6, hidden_size=8, bins=5)
    latent = torch.randn(4, 6)
    assert torch.equal(head(latent), torch.zeros(4))  # zero output layer: uniform over symmetric bins
    assert "bins" not in head.state_dict()  # a constant, not saved
    with torch.no_grad():
        head.net[-1].bias.copy_(torch.tensor([0.0, 0.0, 0.0, 0.0, 50.0]))  # all mass on the last bin, 20
    torch.testing.assert_close(head(latent), torch.full((4,), math.expm1(20.0)))


# ---- the parts in a run ---------------------------------------------------------------------------


@pytest.fixture
def discrete_two_hot(tiny_config):
    return tiny_config("dreamer", **{"dreamer_v3.discrete_classes": 4, "dreamer_v3.two_hot_heads": True, "network.state_size": 3})


def test_a_world_model_with_both_parts_trains_and_imagines(discrete_two_hot, make_batch):
    torch.manual_seed(0)
    agent = Agent(discrete_two_hot, 2, torch.device("cpu"))
    model = agent.world_model
    assert isinstance(model.reward_head, TwoHotHead) and isinstance(agent.behavior.value, TwoHotHead)
    assert model.rssm.stochastic_size == 12
    batch = make_batch()
    output = model.losses(batch, agent_step=0)
    assert all(torch.isfinite(value) for value in output.losses.values())
    # the zero-initialised head is uniform over its bins: the two-hot cross-entropy is ln(bins) per step
    assert model.reward_head.logits(output.rollouts["main"].latent).abs().max().item() == 0.0
    assert output.losses["reward"].item() == pytest.approx(math.log(discrete_two_hot.dreamer_v3.two_hot_bins), rel=1e-5)
    start = model.imagination_start(output)
    imagination = agent.behavior.actor_loss(model, model.model_parameters(), start)
    assert torch.isfinite(imagination.actor_loss)
    value_loss = agent.behavior.value_loss(imagination.latent, imagination.returns)
    value_loss.backward()
    assert all(p.grad is not None for p in agent.behavior.value.parameters())


def test_the_default_backbone_is_unchanged(tiny_config):
    config = tiny_config("minco")
    model = WorldModel.from_config(config, action_dim=2)
    assert type(model.reward_head) is ScalarHead and model.rssm.classes is None
    assert type(Agent(config, 2, torch.device("cpu")).behavior.actor) is Actor
    assert "dreamer_v3" not in config.to_dict()  # old job hashes stay valid


@pytest.mark.parametrize(
    ("method", "overrides", "message"),
    [
        ("denoised-mdp", {"dreamer_v3.two_hot_heads": True}, "two_hot_heads needs world.reward_heads=joint"),
        ("iso-dream", {"dreamer_v3.discrete_classes": 32}, "discrete_classes is not available with iso_dream"),
        ("dreamer", {"dreamer_v3.unimix": 1.0}, "unimix"),
    ],
)
def test_parts_the_rest_of_the_config_cannot_take_are_refused(method, overrides, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config(method, "toy:reach", 0, overrides)


def test_the_hrssm_preset_uses_discrete_latents_and_two_hot_heads():
    dreamer_v3 = resolve_config("hrssm", "dmc_distracted:walker-walk").dreamer_v3
    assert (dreamer_v3.discrete_classes, dreamer_v3.unimix, dreamer_v3.two_hot_heads, dreamer_v3.two_hot_bins) == (32, 0.01, True, 255)
    assert dreamer_v3.return_normalisation
    assert dreamer_v3.bounded_normal_actor and dreamer_v3.actor_max_std == 1.0
    assert dreamer_v3.slow_value_fraction == 0.02


# ---- the bounded Gaussian actor --------------------------------------------------------------


def bounded_actor_with_output(mean_raw: float, std_raw: float) -> BoundedNormalActor:
    """An actor whose network outputs (mean_raw, std_raw) whatever it reads."""
    actor = BoundedNormalActor(latent_size=3, hidden_size=4, action_dim=1, min_std=0.1, max_std=1.0)
    output = actor.net[-1]
    torch.nn.init.zeros_(output.weight)
    with torch.no_grad():
        output.bias.copy_(torch.tensor([mean_raw, std_raw]))
    return actor


def test_the_bounded_actor_has_a_tanh_mean_and_a_sigmoid_std_between_its_bounds():
    actor = bounded_actor_with_output(mean_raw=0.5, std_raw=-1.0)
    mean, std = actor.gaussian(torch.zeros(2, 3))
    torch.testing.assert_close(mean, torch.full((2, 1), math.tanh(0.5)))
    torch.testing.assert_close(std, torch.full((2, 1), 0.9 / (1 + math.exp(-1.0)) + 0.1))  # sigmoid(-1 + 2)
    torch.testing.assert_close(actor.mode(torch.zeros(2, 3)), mean)
    for std_raw, bound in ((-50.0, 0.1), (50.0, 1.0)):
        assert bounded_actor_with_output(0.0, std_raw).gaussian(torch.zeros(1, 3))[1].item() == pytest.approx(bound)


def test_the_bounded_actor_scores_actions_with_the_gaussian_it_describes():
    mean, std, action = torch.tensor([[0.2, -0.5]]), torch.tensor([[0.3, 1.0]]), torch.tensor([[0.5, 0.5]])
    actor = BoundedNormalActor(3, 4, 2)
    by_hand_log_prob = sum(-0.5 * ((a - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi) for a, m, s in ((0.5, 0.2, 0.3), (0.5, -0.5, 1.0)))
    by_hand_entropy = sum(0.5 + 0.5 * math.log(2 * math.pi) + math.log(s) for s in (0.3, 1.0))
    assert actor.log_prob(mean, std, action).item() == pytest.approx(by_hand_log_prob)
    assert actor.entropy(mean, std).item() == pytest.approx(by_hand_entropy)


def test_bounded_actor_samples_beyond_one_are_scaled_back_with_the_gradient_of_the_sample():
    actor = bounded_actor_with_output(mean_raw=3.0, std_raw=50.0)  # mean tanh(3) = 0.995, std 1
    samples = actor.sample(torch.zeros(4000, 3))
    assert samples.abs().max().item() <= 1.0
    assert 0.4 < (samples == 1.0).float().mean().item() < 0.6  # about half of N(0.995, 1) lies above 1
    # one sample above 1: a / |a| with |a| held constant, so its gradient is the unscaled one over |a|
    torch.manual_seed(3)
    noise = torch.randn(1, 1).item()
    assert noise > 0.1
    torch.manual_seed(3)
    sample = actor.sample(torch.zeros(1, 3))
    (gradient,) = torch.autograd.grad(sample.sum(), actor.net[-1].bias)
    unscaled = math.tanh(3.0) + noise
    assert sample.item() == pytest.approx(1.0)
    assert gradient[0].item() == pytest.approx((1 - math.tanh(3.0) ** 2) / unscaled, rel=1e-5)


def test_the_hrssm_agent_acts_with_the_bounded_actor(tiny_config):
    agent = Agent(tiny_config("hrssm"), 2, torch.device("cpu"))
    assert type(agent.behavior.actor) is BoundedNormalActor


# ---- the slow value --------------------------------------------------------------------------


def constant_output(head: torch.nn.Module, value: float) -> None:
    """Make a Gaussian value head output ``value`` whatever it reads."""
    output = head.net[-1]
    with torch.no_grad():
        output.weight.zero_()
        output.bias.fill_(value)


def gaussian_slow_value_agent(tiny_config) -> Agent:
    config = tiny_config("dreamer", **{"dreamer_v3.slow_value_fraction": 0.25})
    return Agent(config, 2, torch.device("cpu"))


def test_the_slow_value_starts_as_the_value_and_moves_its_fraction_toward_it(tiny_config):
    behavior = gaussian_slow_value_agent(tiny_config).behavior
    for value_parameter, slow_parameter in zip(behavior.value.parameters(), behavior.slow_value.parameters(), strict=True):
        torch.testing.assert_close(slow_parameter, value_parameter)
        assert not slow_parameter.requires_grad
    constant_output(behavior.value, 2.0)
    constant_output(behavior.slow_value, 1.0)
    behavior.update_value_copies()
    assert behavior.slow_value.net[-1].bias.item() == pytest.approx(0.25 * 2.0 + 0.75 * 1.0)
    slow_ids = {id(parameter) for parameter in behavior.slow_value.parameters()}
    assert not slow_ids & {id(parameter) for parameter in behavior.critic_parameters()}


def test_the_value_loss_adds_the_nll_of_the_slow_values_prediction(tiny_config):
    behavior = gaussian_slow_value_agent(tiny_config).behavior
    constant_output(behavior.value, 2.0)
    constant_output(behavior.slow_value, 1.0)
    latent = torch.zeros(4, 3, behavior.value.net[0].in_features)
    returns = torch.tensor([[0.0, 1.0, 2.0]] * 3)
    half_log_2pi = 0.5 * math.log(2 * math.pi)
    by_hand = sum(0.5 * (2.0 - r) ** 2 + half_log_2pi for r in (0.0, 1.0, 2.0)) / 3 + 0.5 * (2.0 - 1.0) ** 2 + half_log_2pi
    loss = behavior.value_loss(latent, returns)
    assert loss.item() == pytest.approx(by_hand)
    loss.backward()
    assert all(parameter.grad is None for parameter in behavior.slow_value.parameters())


def test_without_a_slow_value_the_value_loss_is_the_regression_on_the_returns_alone(tiny_config):
    behavior = Agent(tiny_config("dreamer"), 2, torch.device("cpu")).behavior
    assert behavior.slow_value is None
    constant_output(behavior.value, 2.0)
    latent = torch.zeros(2, 1, behavior.value.net[0].in_features)
    assert behavior.value_loss(latent, torch.tensor([[0.0]])).item() == pytest.approx(0.5 * 4.0 + 0.5 * math.log(2 * math.pi))
