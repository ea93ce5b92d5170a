"""Every fast path against the plain float32 eager path it replaces.

Tolerances: layout changes (channels-last, one batched encoder call, fused Adam) reorder float32
sums only, so metrics agree to 1e-4 relative and parameters after three steps to 5e-5 absolute
(a sixth of one Adam step at the model's learning rate: Adam's normalisation can amplify a
reordering of a near-zero gradient into a visible step, but never into a different update); bfloat16
autocast keeps 8 mantissa bits, so its losses agree to 5 % and its gradients point the same way
(cosine > 0.95; measured 0.98 on the tiny model).
"""

import numpy as np
import pytest
import torch

from minco_cli.trainer.agent import Agent
from minco_cli.trainer.networks import Decoder, Encoder
from minco_cli.trainer.precision import cpu_has_amx, resolve_precision
from minco_cli.trainer.rssm import RSSM, Gaussian, observe_views
from minco_cli.trainer.world_model import WorldModel, weighted_total


def _twin(module_class, *args):
    """The plain module and a channels-last copy with the same weights."""
    torch.manual_seed(0)
    plain = module_class(*args, channels_last=False)
    fast = module_class(*args, channels_last=True)
    fast.load_state_dict(plain.state_dict())
    return plain, fast


def _gradients(module):
    return torch.cat([p.grad.reshape(-1) for p in module.parameters()])


@pytest.mark.parametrize(
    ("module_class", "args", "make_input"),
    [
        (Encoder, (1024, 64, 8), lambda: torch.rand(2, 3, 3, 64, 64) * 2 - 1),
        (Decoder, (20, 1024, 8), lambda: torch.randn(2, 3, 20)),
    ],
)
def test_channels_last_convolutions_match_the_plain_layout(module_class, args, make_input):
    plain, fast = _twin(module_class, *args)
    inputs = make_input()
    outputs = [module(inputs) for module in (plain, fast)]
    assert outputs[1].dtype == torch.float32
    torch.testing.assert_close(outputs[1], outputs[0], rtol=1e-5, atol=1e-5)
    for output in outputs:
        output.square().sum().backward()
    torch.testing.assert_close(_gradients(fast), _gradients(plain), rtol=1e-4, atol=1e-5)


def test_decoder_first_deconvolution_as_a_matrix_product_matches_the_transposed_convolution():
    torch.manual_seed(0)
    decoder = Decoder(20, 1024, 8, channels_last=False, out_channels=4)
    latent = torch.randn(2, 3, 20)

    def through_the_layers() -> torch.Tensor:
        hidden = decoder.project(latent.reshape(-1, 20)).reshape(-1, 1024, 1, 1)
        return decoder.deconvs(hidden).reshape(2, 3, 4, 64, 64)

    results = []
    for forward in (through_the_layers, lambda: decoder(latent)):
        decoder.zero_grad()
        images = forward()
        images.square().sum().backward()
        results.append((images.detach(), _gradients(decoder)))
    torch.testing.assert_close(results[1][0], results[0][0], rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(results[1][1], results[0][1], rtol=1e-4, atol=1e-5)


def test_one_batched_encoder_call_equals_one_call_per_view():
    _, encoder = _twin(Encoder, 1024, 64, 8)
    views = [torch.rand(4, 3, 3, 64, 64) for _ in range(2)]
    batched = encoder(torch.cat(views, 1)).chunk(2, 1)
    for together, alone in zip(batched, (encoder(view) for view in views)):
        torch.testing.assert_close(together, alone, rtol=1e-5, atol=1e-6)


def _plain_posterior(rssm, belief, embedding):
    return rssm._distribution(rssm.posterior_net, torch.cat([belief, embedding], -1))


def _plain_observe(rssm, embeddings, actions, is_first):
    """The filter as written in the paper: each step's posterior from concat(belief, embedding)."""
    belief, state = rssm.initial(actions.shape[1], actions.device)
    beliefs, prior_means, means = [], [], []
    for action, embedding, first in zip(actions, embeddings, is_first):
        keep = (1.0 - first).unsqueeze(-1)
        belief, prior = rssm.transition(belief * keep, state * keep, action * keep)
        posterior = _plain_posterior(rssm, belief, embedding)
        state = posterior.mean
        beliefs.append(belief)
        prior_means.append(prior.mean)
        means.append(posterior.mean)
    return torch.stack(beliefs), torch.stack(prior_means), torch.stack(means)


@pytest.mark.parametrize("views", [1, 2])
def test_filtering_views_as_one_batch_with_the_embedding_share_precomputed_matches_the_plain_filter(monkeypatch, views):
    # rssm.posterior() itself goes through the embedding share: the reference here is the concat form
    torch.manual_seed(0)
    rssm = RSSM(action_dim=2, embedding_size=24, belief_size=16, state_size=4, hidden_size=12)
    embeddings = [torch.randn(6, 3, 24, requires_grad=True) for _ in range(views)]
    actions = torch.rand(6, 3, 2) * 2 - 1
    is_first = torch.zeros(6, 3)
    is_first[3, 1] = 1.0  # a sequence that enters a new episode
    monkeypatch.setattr(Gaussian, "sample", lambda self: self.mean)  # the noise is the only difference left
    fast = observe_views(rssm, embeddings, actions, is_first)
    assert len(fast) == views
    fast_loss = sum(rollout.belief.square().sum() + rollout.prior.mean.sum() + rollout.posterior.std.sum() + rollout.posterior.mean.square().sum() for rollout in fast)
    fast_gradients = torch.autograd.grad(fast_loss, [*embeddings, *rssm.parameters()])
    plain_loss = 0.0
    for embedding, rollout in zip(embeddings, fast):
        beliefs, prior_means, means = _plain_observe(rssm, embedding, actions, is_first)
        torch.testing.assert_close(rollout.belief, beliefs, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(rollout.prior.mean, prior_means, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(rollout.posterior.mean, means, rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(rollout.state, means)
        stds = torch.stack([_plain_posterior(rssm, belief, step_embedding).std for belief, step_embedding in zip(beliefs, embedding)])
        plain_loss = plain_loss + beliefs.square().sum() + prior_means.sum() + stds.sum() + means.square().sum()
    plain_gradients = torch.autograd.grad(plain_loss, [*embeddings, *rssm.parameters()])
    belief, embedding = torch.randn(3, 16), torch.randn(3, 24)  # the acting filter's posterior() too
    torch.testing.assert_close(rssm.posterior(belief, embedding).std, _plain_posterior(rssm, belief, embedding).std, rtol=1e-5, atol=1e-6)
    for fast_gradient, plain_gradient in zip(fast_gradients, plain_gradients):
        torch.testing.assert_close(fast_gradient, plain_gradient, rtol=1e-4, atol=1e-6)


def _train(config, batch, fast: bool, steps: int = 3):
    torch.manual_seed(0)
    agent = Agent(config, 2, torch.device("cpu"), channels_last=fast, fused_adam=fast)
    history = []
    for _ in range(steps):
        torch.manual_seed(len(history))  # the same shifts and samples on both paths
        history.append(agent.train_step(batch, agent_step=1000))
    return agent, history


@pytest.mark.parametrize("method", ["minco", "dreamer", "repo", "tia"])
def test_fast_train_steps_match_the_plain_path(tiny_config, make_batch, method):
    config = tiny_config(method)
    batch = make_batch(steps=6, batch=3)
    plain_agent, plain_history = _train(config, batch, fast=False)
    fast_agent, fast_history = _train(config, batch, fast=True)
    for plain_metrics, fast_metrics in zip(plain_history, fast_history):
        assert fast_metrics.keys() == plain_metrics.keys()
        for name, value in plain_metrics.items():
            assert fast_metrics[name] == pytest.approx(value, rel=1e-4, abs=1e-5), name
    plain_parameters = dict(plain_agent.named_parameters())
    for name, parameter in fast_agent.named_parameters():
        torch.testing.assert_close(parameter, plain_parameters[name], rtol=1e-4, atol=5e-5, msg=name)


def test_bf16_autocast_keeps_losses_and_gradient_directions(tiny_config, make_batch):
    batch = make_batch(steps=6, batch=3)
    results = {}
    for precision in ("fp32", "bf16"):
        config = tiny_config("minco", precision=precision)
        torch.manual_seed(0)
        model = WorldModel.from_config(config, action_dim=2)
        agent_like_autocast = torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")
        torch.manual_seed(1)
        with agent_like_autocast:
            output = model.losses(batch, agent_step=1000)
        assert all(term.dtype == torch.float32 for term in output.losses.values())
        weighted_total(output.losses, config.loss.scales).backward()
        results[precision] = ({name: float(term.detach()) for name, term in output.losses.items()}, _gradients(model.encoder))
    (fp32_losses, fp32_gradient), (bf16_losses, bf16_gradient) = results["fp32"], results["bf16"]
    for name, value in fp32_losses.items():
        assert bf16_losses[name] == pytest.approx(value, rel=0.05, abs=0.02), name
    assert torch.nn.functional.cosine_similarity(fp32_gradient, bf16_gradient, dim=0) > 0.95


def test_agent_trains_under_bf16_with_float32_weights(tiny_config, make_batch):
    config = tiny_config("minco", precision="bf16")
    agent = Agent(config, 2, torch.device("cpu"))
    metrics = agent.train_step(make_batch(steps=6, batch=3), agent_step=0)
    assert all(np.isfinite(value) for value in metrics.values())
    assert all(parameter.dtype == torch.float32 for parameter in agent.parameters())


def test_probe_subset_changes_only_the_probe_term(tiny_config, make_batch):
    batch = make_batch(steps=6, batch=3)
    outputs = {}
    for sequences in (1, None):
        torch.manual_seed(0)
        model = WorldModel.from_config(tiny_config("minco", **{"loss.probe_sequences": sequences}), action_dim=2)
        torch.manual_seed(1)
        outputs[sequences] = {name: float(term.detach()) for name, term in model.losses(batch, agent_step=0).losses.items()}
    subset, whole = outputs[1], outputs[None]
    assert subset["probe"] != whole["probe"]
    assert {name: value for name, value in subset.items() if name != "probe"} == {
        name: value for name, value in whole.items() if name != "probe"
    }


def test_precision_auto_picks_bf16_only_where_it_is_fast(tmp_path):
    assert resolve_precision("fp32", torch.device("cpu")) == torch.float32
    assert resolve_precision("bf16", torch.device("cpu")) == torch.bfloat16
    expected = torch.bfloat16 if cpu_has_amx() else torch.float32
    assert resolve_precision("auto", torch.device("cpu")) == expected
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor : 0\nflags : fpu avx512f avx512_bf16 amx_bf16 amx_tile\n")
    assert cpu_has_amx(cpuinfo)
    cpuinfo.write_text("processor : 0\nflags : fpu avx512f avx512_bf16\n")
    assert not cpu_has_amx(cpuinfo)
    assert not cpu_has_amx(tmp_path / "missing")


def test_tanh_gaussian_log_prob_matches_torch_distributions():
    from torch.distributions import Independent, Normal, TanhTransform, TransformedDistribution

    from minco_cli.trainer.networks import Actor, tanh_gaussian_log_prob

    torch.manual_seed(0)
    actor = Actor(latent_size=10, hidden_size=16, action_dim=3)
    latent = torch.randn(4, 10)
    mean, std = actor.gaussian(latent)
    noise = torch.randn(7, 4, 3)
    pre_tanh = mean + std * noise
    fast = tanh_gaussian_log_prob(noise, pre_tanh, std)
    reference_distribution = Independent(TransformedDistribution(Normal(mean, std), TanhTransform(cache_size=1)), 1)
    reference = reference_distribution.log_prob(torch.tanh(pre_tanh))
    torch.testing.assert_close(fast, reference, rtol=1e-4, atol=1e-4)
    fast_gradients = torch.autograd.grad(fast.mean(), list(actor.parameters()), retain_graph=True)
    reference_gradients = torch.autograd.grad(reference.mean(), list(actor.parameters()))
    for fast_gradient, reference_gradient in zip(fast_gradients, reference_gradients):
        torch.testing.assert_close(fast_gradient, reference_gradient, rtol=1e-3, atol=1e-4)
