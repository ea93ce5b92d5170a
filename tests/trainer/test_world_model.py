"""The world model's terms: which exist per method, and how the views are paired."""

import pytest
import torch

from minco_cli.trainer.augment import random_shift
from minco_cli.trainer.world_model import WorldModel, weighted_total


@pytest.mark.parametrize(
    ("method", "terms"),
    [
        ("minco", {"reward", "kl", "simsiam", "inverse_dynamics", "probe"}),
        ("dreamer", {"reward", "kl", "reconstruction"}),
        ("repo", {"reward", "kl", "probe"}),
        ("minco-no-inv", {"reward", "kl", "simsiam", "probe"}),
        ("minco-no-simsiam", {"reward", "kl", "inverse_dynamics", "probe"}),
        ("repo-simsiam", {"reward", "kl", "simsiam", "probe"}),
        ("dreamer-tvd", {"reward", "kl", "reconstruction"}),
        ("tia", {"reward", "kl", "reconstruction", "kl_distractor", "reward_dissociation_distractor", "reconstruction_distractor"}),
    ],
)
def test_each_method_has_exactly_its_terms(tiny_config, make_batch, method, terms):
    config = tiny_config(method)
    model = WorldModel.from_config(config, action_dim=2)
    output = model.losses(make_batch(), agent_step=0)
    assert set(output.losses) == terms == set(config.active_losses())
    assert torch.isfinite(weighted_total(output.losses, config.loss.scales))


def test_a_term_without_scale_is_refused():
    with pytest.raises(AssertionError, match="simsiam"):
        weighted_total({"simsiam": torch.tensor(1.0)}, {"reward": 1.0})


def test_probe_gradients_never_reach_encoder_or_rssm(tiny_config, make_batch):
    model = WorldModel.from_config(tiny_config("minco"), action_dim=2)
    output = model.losses(make_batch(), agent_step=0)
    output.losses["probe"].backward()
    upstream = list(model.encoder.parameters()) + list(model.rssm.parameters())
    assert all(p.grad is None or torch.count_nonzero(p.grad) == 0 for p in upstream)
    assert any(p.grad is not None and torch.count_nonzero(p.grad) > 0 for p in model.decoder.parameters())


def test_reconstruction_gradients_do_reach_encoder(tiny_config, make_batch):
    model = WorldModel.from_config(tiny_config("dreamer"), action_dim=2)
    model.losses(make_batch(), agent_step=0).losses["reconstruction"].backward()
    assert any(p.grad is not None and torch.count_nonzero(p.grad) > 0 for p in model.encoder.parameters())


class RecordingInverse(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.calls = []

    def forward(self, embedding, next_embedding):
        self.calls.append((embedding, next_embedding))
        return torch.zeros(*embedding.shape[:-1], 2), torch.ones(*embedding.shape[:-1], 2)


def test_cross_inverse_dynamics_pairs_views_across_time(tiny_config):
    model = WorldModel.from_config(tiny_config("minco"), action_dim=2)
    recorder = RecordingInverse()
    model.inverse_dynamics = recorder
    first, second = torch.randn(5, 3, 7), torch.randn(5, 3, 7)
    model.cross_inverse_dynamics([first, second], torch.zeros(4, 3, 2), torch.ones(4, 3))
    (now_a, after_a), (now_b, after_b) = recorder.calls
    assert torch.equal(now_a, first[:-1]) and torch.equal(after_a, second[1:])  # (view1_t, view2_t+1)
    assert torch.equal(now_b, second[:-1]) and torch.equal(after_b, first[1:])  # (view2_t, view1_t+1)


def test_terminal_transitions_are_masked_in_inverse_dynamics(tiny_config):
    model = WorldModel.from_config(tiny_config("minco", **{"loss.inverse_likelihood": "squared"}), action_dim=2)
    model.inverse_dynamics = RecordingInverse()  # predicts zeros
    actions = torch.ones(4, 3, 2)
    mask = torch.ones(4, 3)
    full = model.cross_inverse_dynamics([torch.randn(5, 3, 7)] * 2, actions, mask)
    actions[2, 1] = 100.0
    mask[2, 1] = 0.0
    masked = model.cross_inverse_dynamics([torch.randn(5, 3, 7)] * 2, actions, mask)
    assert full.item() == pytest.approx(1.0) and masked.item() == pytest.approx(1.0)


def test_sequence_shift_is_one_per_sequence_and_the_same_at_every_step():
    torch.manual_seed(0)
    frame = torch.rand(1, 4, 3, 16, 16)
    sequences = frame.expand(6, 4, 3, 16, 16).contiguous()  # every time step shows the same image
    shifted = random_shift(sequences, 0.2, "sequence")
    assert torch.allclose(shifted, shifted[:1].expand_as(shifted))  # same shift along time
    assert not torch.allclose(shifted[0, 0], shifted[0, 1])  # different sequences, different shifts
    assert not torch.allclose(shifted, sequences)


def test_timestep_shift_is_shared_by_sequences_and_varies_in_time():
    torch.manual_seed(0)
    frame = torch.rand(1, 1, 3, 16, 16)
    images = frame.expand(6, 4, 3, 16, 16).contiguous()
    shifted = random_shift(images, 0.2, "timestep")
    assert torch.allclose(shifted, shifted[:, :1].expand_as(shifted))  # same across the batch
    assert not torch.allclose(shifted[0], shifted[1])


def test_two_views_differ_and_each_keeps_one_shift_along_time(tiny_config):
    model = WorldModel.from_config(tiny_config("minco", **{"augmentation.max_shift": 0.2}), action_dim=2)
    frames = torch.randint(0, 256, (1, 2, 3, 64, 64), dtype=torch.uint8).expand(5, 2, 3, 64, 64)
    first, second = model.views(frames)
    assert not torch.allclose(first, second)
    for view in (first, second):
        assert torch.allclose(view, view[:1].expand_as(view))


def test_rssm_views_first_filters_only_view_one(tiny_config, make_batch):
    both = WorldModel.from_config(tiny_config("minco"), action_dim=2)
    first_only = WorldModel.from_config(tiny_config("minco", **{"loss.rssm_views": "first"}), action_dim=2)
    filtered_widths = []
    for model in (both, first_only):
        original = model.rssm.observe
        model.rssm.observe = lambda embeddings, *args, _o=original: filtered_widths.append(embeddings.shape[1]) or _o(embeddings, *args)
        model.losses(make_batch(batch=3), agent_step=0)
    assert filtered_widths == [6, 3]  # "both": the two views as one batch; "first": view one alone


@pytest.mark.parametrize("method", ["minco", "tia"])
def test_filtering_from_the_embeddings_is_the_filtering_step(tiny_config, method):
    model = WorldModel.from_config(tiny_config(method), action_dim=2)
    images, action = torch.rand(3, 3, 64, 64) * 2 - 1, torch.rand(3, 2) * 2 - 1
    previous = model.initial_latents(3, torch.device("cpu"))
    embeddings = model.embed_frame(images)
    assert set(embeddings) == set(model.encoders)  # tia: the task and the distractor encoder
    torch.manual_seed(0)
    stepped = model.filter_step(previous, action, images)
    torch.manual_seed(0)
    embedded = model.filter_embedded(previous, action, embeddings)
    assert set(stepped) == set(embedded) == set(model.branch_names)
    for name in stepped:
        torch.testing.assert_close(embedded[name].belief, stepped[name].belief)
        torch.testing.assert_close(embedded[name].state, stepped[name].state)


def test_the_reward_overshoot_term_rolls_each_latent_ahead_with_the_next_actions_to_the_next_rewards(tiny_config, make_batch):
    config = tiny_config("minco", **{"loss.reward_overshoot_steps": 2, "loss.scales": {**tiny_config().loss.scales, "reward_overshoot": 1.0}})
    model = WorldModel.from_config(config, action_dim=2)
    batch = make_batch(steps=6)
    output = model.losses(batch, agent_step=0)
    assert set(output.losses) == set(config.active_losses()) and "reward_overshoot" in output.losses
    transition = model.rssm.embed_state_action.weight
    (gradient,) = torch.autograd.grad(output.losses["reward_overshoot"], [transition], retain_graph=True)
    assert gradient.any()  # the term trains the prior's transition
    # alignment: latent i (frame i + 1, after a_i) rolls with a_i+1 .. and predicts rewards i+1 ..;
    # a_0 and reward 0 are never used, and an episode end (frame 2 last) cuts the rolls across it
    actions = batch.actions[:-1].clone().requires_grad_(True)
    rewards = batch.rewards[:-1].clone().requires_grad_(True)
    mask = torch.ones_like(rewards)
    mask[2] = 0.0
    term = model._reward_overshoot_loss(output.rollouts, actions, rewards, mask)
    action_gradient, reward_gradient = torch.autograd.grad(term, [actions, rewards])
    assert not action_gradient[0].any() and all(action_gradient[step].any() for step in (1, 3, 4))
    assert not reward_gradient[0].any() and not reward_gradient[2].any()
    assert all(reward_gradient[step].any() for step in (1, 3, 4))


def test_the_reward_overshoot_needs_its_scale_and_room_in_the_sequence(tiny_config):
    from minco_cli.trainer.config import ConfigError

    with pytest.raises(ConfigError, match=r"no scale for active loss term\(s\) \['reward_overshoot'\]"):
        tiny_config("minco", **{"loss.reward_overshoot_steps": 2})
    scales = {**tiny_config().loss.scales, "reward_overshoot": 1.0}
    with pytest.raises(ConfigError, match=r"loss.reward_overshoot_steps=5 .* schedule.sequence_length - 2 = 4"):
        tiny_config("minco", **{"loss.reward_overshoot_steps": 5, "loss.scales": scales})
    assert tiny_config("minco", **{"loss.reward_overshoot_steps": 4, "loss.scales": scales}).loss.reward_overshoot_steps == 4


def test_the_embedding_prediction_term_asks_view_1s_latent_for_view_2s_embedding(tiny_config, make_batch):
    from minco_cli.trainer import losses as L
    from minco_cli.trainer.config import ConfigError

    with pytest.raises(ConfigError, match=r"no scale for active loss term\(s\) \['embedding_prediction'\]"):
        tiny_config("minco", **{"loss.embedding_prediction": True})
    config = tiny_config("minco", **{"loss.embedding_prediction": True, "loss.scales": {**tiny_config().loss.scales, "embedding_prediction": 1.0}})
    model = WorldModel.from_config(config, action_dim=2)
    batch = make_batch(steps=5)
    torch.manual_seed(3)
    output = model.losses(batch, agent_step=0)
    assert set(output.losses) == set(config.active_losses()) and "embedding_prediction" in output.losses
    # the same shifts again: the term is view 1's filtered latent (frames 1..) against view 2's embeddings
    torch.manual_seed(3)
    second_view = model.embed(model.views(batch.frames))[model.branch_names[0]][1]
    predicted = model.embedding_predictor(output.rollouts[model.branch_names[0]].latent)
    torch.testing.assert_close(output.losses["embedding_prediction"], L.embedding_prediction_loss(predicted, second_view[1:]))
    posterior = model.rssm.posterior_net[0].weight
    (gradient,) = torch.autograd.grad(output.losses["embedding_prediction"], [posterior])
    assert gradient.any()  # the term reaches the latent, not only its head


def test_the_embedding_prediction_loss_stops_the_gradient_at_the_embedding():
    from minco_cli.trainer import losses as L

    prediction = torch.randn(4, 3, 8, requires_grad=True)
    embedding = torch.randn(4, 3, 8, requires_grad=True)
    loss = L.embedding_prediction_loss(prediction, embedding)
    loss.backward()
    assert embedding.grad is None and prediction.grad is not None and prediction.grad.any()
    assert L.embedding_prediction_loss(embedding, embedding).item() == pytest.approx(-1.0)
