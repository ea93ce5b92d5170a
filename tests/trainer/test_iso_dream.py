"""The Iso-Dream preset (Pan et al., NeurIPS 2022): its losses and parts by hand, its gradient paths, runs."""

import math

import numpy as np
import pytest
import torch

from minco_cli.trainer import losses as L
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.config import ConfigError
from minco_cli.trainer.iso_dream import (
    NONCONTROLLABLE,
    BackgroundDecoder,
    EmbeddingDrivenBranch,
    FutureAttention,
    IsoDreamWorldModel,
    compose_three_part_image,
)
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.rssm import Gaussian
from minco_cli.trainer.run import train
from minco_cli.trainer.world_model import WorldModel, weighted_total
from trainer_helpers import run_records

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)

# the tiny run's 6-frame sequences: a 2-frame background, 3 teacher-forced steps, then 2 open loop
TINY_ISO = {"iso_dream.background_frames": 2, "iso_dream.teacher_forced_steps": 3}


def _one_dim(mean, std, requires_grad=False):
    """A 1-D Gaussian per time step, batch 1: (T, 1, 1) tensors."""
    return Gaussian(torch.tensor(mean).reshape(-1, 1, 1).requires_grad_(requires_grad), torch.tensor(std).reshape(-1, 1, 1))


def test_inverse_dynamics_loss_is_the_unit_gaussian_nll_summed_over_actions_by_hand():
    predicted = torch.tensor([[[0.5, -1.0]], [[3.0, 3.0]]])  # (T=2, B=1, A=2)
    action = torch.tensor([[[1.0, 0.0]], [[0.0, 0.0]]])
    mask = torch.tensor([[1.0], [0.0]])  # the second transition crosses an episode end
    # (0.5^2 + 1^2) / 2 + 2 ln sqrt(2 pi), averaged over the one kept transition
    expected = 0.625 + 2 * _HALF_LOG_2PI
    assert L.iso_dream_inverse_dynamics_loss(predicted, action, mask).item() == pytest.approx(expected)


def test_mean_clipped_kl_balances_the_sides_by_hand():
    posterior = _one_dim([0.5, 2.5], [1.0, 1.0], requires_grad=True)
    prior = _one_dim([0.0, 0.0], [1.0, 1.0], requires_grad=True)
    # KL per step = (m_q - m_p)^2 / 2 = 0.125 and 3.125; mean 1.625 > 1 free nat
    loss, value = L.mean_clipped_balanced_kl(posterior, prior, balance_ratio=4.0, free_nats=1.0)
    assert loss.item() == pytest.approx(1.625) and value.item() == pytest.approx(1.625)
    loss.backward()
    # d mean KL / d m_q = m_q / 2 per step; the posterior side has weight 1 - 0.8, the prior side 0.8
    torch.testing.assert_close(posterior.mean.grad.flatten(), 0.2 * torch.tensor([0.25, 1.25]))
    torch.testing.assert_close(prior.mean.grad.flatten(), -0.8 * torch.tensor([0.25, 1.25]))


def test_mean_clipped_kl_gives_no_gradient_while_the_mean_is_under_the_free_nats():
    posterior = _one_dim([0.5, 2.5], [1.0, 1.0], requires_grad=True)
    prior = _one_dim([0.0, 0.0], [1.0, 1.0])
    # mean KL 1.625 < 2 free nats: the loss is the constant 2, although step 2 (3.125) is above them
    loss, _ = L.mean_clipped_balanced_kl(posterior, prior, balance_ratio=4.0, free_nats=2.0)
    assert loss.item() == pytest.approx(2.0)
    (gradient,) = torch.autograd.grad(loss, posterior.mean)
    assert not gradient.any()
    # clipping each step instead (balanced_kl) would train step 2
    per_step, _ = L.balanced_kl(posterior, prior, 4.0, 2.0)
    assert torch.autograd.grad(per_step, posterior.mean)[0].flatten()[1] > 0


def test_three_part_image_composition_by_hand():
    # one pixel: controllable image (0.5, -2 -> clamped to -1, 0.25), mask logit 0 -> m_c = 0.5;
    # noncontrollable image (1, 1, 1), mask logit ln(1/3) -> m_n = 0.25; background 0.2
    controllable = torch.tensor([0.5, -2.0, 0.25, 0.0]).reshape(4, 1, 1)
    noncontrollable = torch.tensor([1.0, 1.0, 1.0, math.log(1 / 3)]).reshape(4, 1, 1)
    background = torch.full((3, 1, 1), 0.2)
    image, mask_c, mask_n = compose_three_part_image(controllable, noncontrollable, background)
    expected = 0.5 * torch.tensor([0.5, -1.0, 0.25]) + 0.25 * torch.ones(3) + 0.25 * 0.2
    torch.testing.assert_close(image.flatten(), expected)
    assert mask_c.item() == pytest.approx(0.5) and mask_n.item() == pytest.approx(0.25)


def test_three_part_background_weight_is_one_minus_both_masks_and_may_be_negative():
    # both mask logits large: m_c = m_n ~ 1, so the background enters with weight ~ -1, as in the reference
    controllable = torch.tensor([0.0, 0.0, 0.0, 30.0]).reshape(4, 1, 1)
    noncontrollable = torch.tensor([0.0, 0.0, 0.0, 30.0]).reshape(4, 1, 1)
    image, _, _ = compose_three_part_image(controllable, noncontrollable, torch.full((3, 1, 1), 0.5))
    torch.testing.assert_close(image.flatten(), torch.full((3,), -0.5))


def test_future_attention_by_hand():
    attention = FutureAttention(query_size=1, memory_size=1)
    with torch.no_grad():
        for layer in (attention.query, attention.key, attention.value, attention.output):
            layer.bias.zero_()
        attention.query.weight.copy_(torch.tensor([[1.0], [0.0]]))  # q = (l, 0)
        attention.key.weight.copy_(torch.tensor([[1.0], [0.0]]))  # k_i = (m_i, 0)
        attention.value.weight.copy_(torch.tensor([[1.0], [1.0]]))  # v_i = (m_i, m_i)
        attention.output.weight.copy_(torch.tensor([[1.0, 0.0]]))  # out = first value coordinate
    latent = torch.tensor([[1.0]])
    memory = torch.tensor([[[0.0], [2.0]]])  # W = 2 future latents
    # scores l * m_i / sqrt(2) = (0, sqrt 2); output = l + sum_i softmax_i * m_i
    weight_2 = math.exp(math.sqrt(2)) / (1 + math.exp(math.sqrt(2)))
    assert attention(latent, memory).item() == pytest.approx(1.0 + 2.0 * weight_2)
    torch.testing.assert_close(attention.weights(latent, memory), torch.tensor([[1 - weight_2, weight_2]]))


def test_embedding_driven_branch_is_teacher_forced_then_open_loop_and_resets():
    torch.manual_seed(0)
    branch = EmbeddingDrivenBranch(embedding_size=3, belief_size=4, state_size=2, hidden_size=5, min_std=0.1)
    embeddings = torch.randn(6, 2, 3, requires_grad=True)  # frames 0..5 of 2 sequences
    rollout = branch.observe(embeddings, teacher_forced_steps=3)
    assert rollout.belief.shape == (5, 2, 4) and rollout.posterior is None
    (gradient,) = torch.autograd.grad(rollout.belief[-1].sum(), embeddings)
    # steps 1..3 read frames 0..2; frames 3..5 never reach the branch (frame 5 is only decoded)
    assert gradient[:3].abs().sum(-1).min() > 0 and not gradient[3:].any()
    is_first = torch.zeros(5, 2)
    is_first[1, 0] = 1.0  # frame 2 of sequence 0 starts an episode
    reset = branch.observe(embeddings, teacher_forced_steps=5, is_first=is_first)
    (gradient,) = torch.autograd.grad(reset.belief[-1, 0].sum(), embeddings)
    # before frame 2: frame 0 fed step 1 only, and frame 1 (the old episode's) is zeroed at the reset
    assert not gradient[:2, 0].any() and gradient[2:5, 0].abs().sum() > 0 and not gradient[:, 1].any()


def test_background_decoder_reads_only_the_first_frames():
    decoder = BackgroundDecoder(embedding_size=8, frames=2, depth=4, channels_last=False)
    embeddings = torch.randn(5, 3, 8, requires_grad=True)
    background = decoder(embeddings)
    assert background.shape == (3, 3, 64, 64) and background.abs().max() <= 1.0
    (gradient,) = torch.autograd.grad(background.sum(), embeddings)
    assert gradient[:2].abs().sum() > 0 and not gradient[2:].any()


# ---- the preset in the trainer ----------------------------------------------------------------


@pytest.fixture
def iso_config(tiny_config):
    def make(method="iso-dream", **overrides):
        return tiny_config(method, **{**TINY_ISO, **overrides})

    return make


def _grads(parameters):
    """Whether any of ``parameters`` got a nonzero gradient."""
    return any(p.grad is not None and p.grad.any() for p in parameters)


def test_the_preset_resolves_for_distracted_dmc_with_the_reference_settings():
    config = resolve_config("iso-dream", "dmc_distracted:walker-walk")
    assert config.iso_dream.enabled and config.iso_dream.policy_window == 0
    assert (config.iso_dream.teacher_forced_steps, config.iso_dream.background_frames) == (40, 10)
    assert config.kl.balance_ratio / (config.kl.balance_ratio + 1) == pytest.approx(0.8)  # kl_balance 0.8
    assert set(config.active_losses()) == {"reward", "kl", "reconstruction", "inverse_dynamics"}
    assert resolve_config("iso-dream-rollout", "dmc_distracted:walker-walk").iso_dream.policy_window == 5
    assert "iso_dream" in config.to_dict() and "iso_dream" not in resolve_config("minco", "toy:reach").to_dict()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"augmentation.views": 2}, "augmentation.views=1"),
        ({"loss.inverse_dynamics": "cross"}, "difference or off"),
        ({"schedule.sequence_length": 50, "iso_dream.background_frames": 60}, "shorter than iso_dream.background_frames"),
    ],
)
def test_contradictory_iso_dream_settings_are_refused(iso_config, overrides, message):
    with pytest.raises(ConfigError, match=message):
        iso_config(**overrides)


def test_a_policy_window_needs_iso_dream(tiny_config):
    with pytest.raises(ConfigError, match="iso_dream.policy_window needs iso_dream.enabled"):
        tiny_config("dreamer", **{"iso_dream.policy_window": 3})


def test_the_world_model_has_both_branches_and_exactly_the_configured_terms(iso_config, make_batch):
    config = iso_config()
    model = WorldModel.from_config(config, action_dim=2)
    assert isinstance(model, IsoDreamWorldModel) and model.decoder is None and model.inverse_dynamics is None
    output = model.losses(make_batch(steps=6), agent_step=0)
    assert set(output.losses) == set(config.active_losses())
    assert torch.isfinite(weighted_total(output.losses, config.loss.scales))
    assert output.rollouts[NONCONTROLLABLE].belief.shape == (5, 3, config.network.belief_size)


def test_the_three_encoders_share_their_first_two_conv_layers_only(iso_config):
    model = WorldModel.from_config(iso_config(), action_dim=2)
    trunk = {id(p) for p in model.encoder.convs[:4].parameters()}
    assert len(trunk) == 4  # the first two convs' weights and biases
    others = [model.noncontrollable_encoder, model.background_encoder]
    assert all({id(p) for p in encoder.convs[0].parameters()} == trunk for encoder in others)
    heads = [{id(p) for p in encoder.parameters()} - trunk for encoder in (model.encoder, *others)]
    assert [len(head) for head in heads] == [4, 4, 4] and len(set().union(*heads)) == 12  # no head shared


def _term_gradients(config, make_batch, term):
    """Which parts of a fresh Iso-Dream world model one loss term reaches."""
    model = WorldModel.from_config(config, action_dim=2)
    model.losses(make_batch(steps=6), agent_step=0).losses[term].backward()
    return {
        "encoder trunk": _grads(model.encoder.convs[:4].parameters()),
        "controllable encoder": _grads(model.encoder.convs[4:].parameters()),
        "controllable rssm": _grads(model.rssm.parameters()),
        "noncontrollable encoder": _grads(model.noncontrollable_encoder.convs[1:].parameters()),
        "noncontrollable branch": _grads(model.noncontrollable.parameters()),
        "background": _grads([*model.background_encoder.convs[1:].parameters(), *model.image_decoder.background.parameters()]),
        "inverse head": _grads(model.difference_inverse_dynamics.parameters()),
        "reward head": _grads(model.reward_head.parameters()),
    }


@pytest.mark.parametrize(
    ("term", "reached"),
    [
        # the inverse dynamics reads the controllable encoder's embeddings only, not any branch's transition
        ("inverse_dynamics", {"encoder trunk", "controllable encoder", "inverse head"}),
        # the noncontrollable branch has no KL (no posterior) and the reward reads the controllable latent
        ("kl", {"encoder trunk", "controllable encoder", "controllable rssm"}),
        ("reward", {"encoder trunk", "controllable encoder", "controllable rssm", "reward head"}),
        # the three-part image reaches every encoder and both branches, never the two heads
        (
            "reconstruction",
            {"encoder trunk", "controllable encoder", "controllable rssm", "noncontrollable encoder", "noncontrollable branch", "background"},
        ),
    ],
)
def test_each_term_reaches_only_its_parts(iso_config, make_batch, term, reached):
    gradients = _term_gradients(iso_config(**{"kl.free_nats": 0.0}), make_batch, term)
    assert {part for part, has in gradients.items() if has} == reached


def test_the_noncontrollable_branch_never_takes_the_action(iso_config, make_batch):
    model = WorldModel.from_config(iso_config("iso-dream-rollout"), action_dim=2)
    batch = make_batch(steps=6)
    batch.actions.requires_grad_(True)
    output = model.losses(batch, agent_step=0)
    (to_actions,) = torch.autograd.grad(output.rollouts[NONCONTROLLABLE].latent.sum(), batch.actions, allow_unused=True)
    assert to_actions is None
    (controllable,) = torch.autograd.grad(output.rollouts["controllable"].latent.sum(), batch.actions)
    assert controllable.any()  # the check can fail: the controllable branch does take it
    # imagination: the windows the policy reads are rolled from the start alone, whatever it does
    start = model.imagination_start(output)
    torch.manual_seed(1)
    first = model.imagine(start, _ConstantPolicy(-1.0), steps=3)
    torch.manual_seed(1)
    second = model.imagine(start, _ConstantPolicy(1.0), steps=3)
    controllable_size = model.latent_size(["controllable"])
    torch.testing.assert_close(first.policy_latent[..., controllable_size:], second.policy_latent[..., controllable_size:])
    assert not torch.allclose(first.policy_latent[..., :controllable_size], second.policy_latent[..., :controllable_size])


class _ConstantPolicy:
    def __init__(self, value):
        self.value = value

    def sample(self, latent):
        return torch.full((*latent.shape[:-1], 2), self.value)


def test_the_attention_trains_with_the_value_and_not_with_the_actor(iso_config, make_batch):
    agent = Agent(iso_config("iso-dream-rollout"), 2, torch.device("cpu"))
    output = agent.world_model.losses(make_batch(steps=6), agent_step=0)
    start = agent.world_model.imagination_start(output)
    imagination = agent.behavior.actor_loss(agent.world_model, agent.world_model.model_parameters(), start)
    attention = list(agent.behavior.input_network.parameters())
    assert all(g is None for g in torch.autograd.grad(imagination.actor_loss, attention, allow_unused=True, retain_graph=True))
    actor = torch.autograd.grad(imagination.actor_loss, list(agent.behavior.actor.parameters()), retain_graph=True)
    assert any(g.any() for g in actor)
    value_loss = agent.behavior.value_loss(imagination.latent, imagination.returns)
    assert any(g is not None and g.any() for g in torch.autograd.grad(value_loss, attention))
    assert {id(p) for p in attention} <= {id(p) for group in agent.value_optimizer.param_groups for p in group["params"]}


def test_acting_rolls_the_noncontrollable_branch_from_the_filtered_state(iso_config):
    agent = Agent(iso_config("iso-dream-rollout"), 2, torch.device("cpu"))
    frames = np.random.default_rng(0).integers(0, 256, (2, 3, 64, 64), dtype=np.uint8)
    _, state = agent.act(frames[0], agent.initial_policy_state(), explore=True)
    noncontrollable = state.latents[NONCONTROLLABLE]
    # the next step's input is this frame's noncontrollable embedding
    images = torch.as_tensor(frames[0]).float()[None] / 127.5 - 1.0
    torch.testing.assert_close(noncontrollable.carry, agent.world_model.noncontrollable_encoder(images))
    # so the next filtered belief depends on the frame seen now
    after = [agent.act(frames[1], agent.act(frame, agent.initial_policy_state(), explore=True)[1], explore=True)[1] for frame in frames]
    assert not torch.allclose(after[0].latents[NONCONTROLLABLE].belief, after[1].latents[NONCONTROLLABLE].belief)
    window = agent.world_model.policy_latent(state.latents)
    assert window.shape[-1] == agent.world_model.policy_latent_size == agent.behavior.input_network.feature_size + 5 * (
        agent.world_model.noncontrollable.latent_size
    )


def test_the_rollout_variant_filters_its_noncontrollable_branch_from_the_embeddings_too(iso_config):
    model = Agent(iso_config("iso-dream-rollout"), 2, torch.device("cpu")).world_model
    images, action = torch.rand(2, 3, 64, 64) * 2 - 1, torch.rand(2, 2) * 2 - 1
    previous = model.initial_latents(2, torch.device("cpu"))
    embeddings = model.embed_frame(images)
    torch.testing.assert_close(embeddings[NONCONTROLLABLE], model.noncontrollable_encoder(images))
    torch.manual_seed(0)
    stepped = model.filter_step(previous, action, images)
    torch.manual_seed(0)
    embedded = model.filter_embedded(previous, action, embeddings)
    assert set(stepped) == set(embedded) and NONCONTROLLABLE in stepped
    for name in stepped:
        torch.testing.assert_close(embedded[name].state, stepped[name].state)
    torch.testing.assert_close(embedded[NONCONTROLLABLE].carry, stepped[NONCONTROLLABLE].carry)


def test_the_gradient_cosine_diagnostic_compares_reconstruction_and_kl_on_the_encoder(iso_config, make_batch):
    agent = Agent(iso_config(**{"kl.free_nats": 0.0}), 2, torch.device("cpu"))
    metrics = agent.train_step(make_batch(steps=6), agent_step=0, diagnose=True)
    assert -1.0 <= metrics["grad_cosine"] <= 1.0



@pytest.mark.parametrize("method", ["iso-dream", "iso-dream-rollout"])
def test_the_preset_trains_with_finite_losses_and_resumes_exactly_after_a_kill(iso_config, tmp_path, killed_and_resumed, method):
    config = iso_config(method)
    summary = train(config, tmp_path / "straight")
    assert summary["status"] == "done"
    reference = run_records(tmp_path / "straight")
    train_lines = [r for r in reference if r["kind"] == "train"]
    assert train_lines and {"loss/reconstruction", "loss/inverse_dynamics", "loss/kl", "loss/actor"} <= set(train_lines[0])

    assert killed_and_resumed(config, tmp_path / "crashed") == reference
