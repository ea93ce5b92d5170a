"""HRSSM (Sun et al., ICML 2024) as the ``hrssm`` preset: its losses by hand, the masking, the EMA
target, which parameters each term reaches, and short runs that resume exactly."""

import math
import textwrap

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from minco_cli.cli import app
from minco_cli.runner.expand import expand
from minco_cli.runner.recipe import load_recipe
from minco_cli.trainer import losses as L
from minco_cli.trainer.agent import Agent
from minco_cli.trainer.bench import time_trainer
from minco_cli.trainer.config import ConfigError
from minco_cli.trainer.hrssm import HRSSMWorldModel, cube_mask
from minco_cli.trainer.networks import ema_update_
from minco_cli.trainer.presets import resolve_config
from minco_cli.trainer.run import train
from minco_cli.trainer.world_model import WorldModel, preprocess, weighted_total
from trainer_helpers import finite_train_lines, run_records


# ---- the losses, by hand ----------------------------------------------------------------------


def test_latent_reconstruction_is_the_squared_distance_of_the_normalised_projections():
    online = torch.tensor([[3.0, 4.0], [1.0, 0.0], [1e-4, 0.0]], requires_grad=True)
    target = torch.tensor([[0.0, 2.0], [1.0, 0.0], [1.0, 0.0]], requires_grad=True)
    # rows: (0.6, 0.8) vs (0, 1): 0.36 + 0.04; equal directions: 0; a norm under 1e-3 is divided by
    # 1e-3: (0.1, 0) vs (1, 0): 0.81
    expected = (0.40 + 0.0 + 0.81) / 3
    loss = L.latent_reconstruction_loss(online, target)
    assert loss.item() == pytest.approx(expected)
    loss.backward()
    assert online.grad is not None and target.grad is None  # the target is detached


def test_bisimulation_is_the_huber_error_of_latent_distances_against_reward_and_next_distances():
    root_half = math.sqrt(0.5)
    # (T=1, B=2, 2): two samples; online and target posteriors z, z' and next-step priors p, p'
    z = torch.tensor([[[1.0, 0.0], [0.0, 1.0]]], requires_grad=True)
    z_target = torch.tensor([[[1.0, 0.0], [1.0, 1.0]]], requires_grad=True)
    p = torch.tensor([[[1.0, 0.0], [-1.0, 0.0]]], requires_grad=True)
    p_target = torch.tensor([[[1.0, 0.0], [0.0, 1.0]]], requires_grad=True)
    reward = torch.tensor([[0.0, 1.5]])
    # d(u, v) = 1 - cos; pair (i, j): d(z_i, z'_j) against |r_i - r_j| + 0.5 d(p_i, p'_j)
    #   (1, 1): 0 against 0 + 0.5 * 0               error 0
    #   (1, 2): 1 - sqrt(1/2) against 1.5 + 0.5 * 1  error -(1 + sqrt(1/2)), Huber |e| - 0.5
    #   (2, 1): 1 against 1.5 + 0.5 * 2              error -1.5, Huber 1.0
    #   (2, 2): 1 - sqrt(1/2) against 0 + 0.5 * 1    error 0.5 - sqrt(1/2), Huber e^2 / 2
    expected = (0.0 + (1.0 + root_half - 0.5) + 1.0 + 0.5 * (0.5 - root_half) ** 2) / 4
    loss = L.bisimulation_loss(z, z_target, p, p_target, reward, discount=0.5)
    assert loss.item() == pytest.approx(expected)
    loss.backward()
    assert z.grad is not None and z.grad.any()
    assert all(tensor.grad is None for tensor in (z_target, p, p_target))  # the bisimulation target is detached


# ---- masking ----------------------------------------------------------------------------------


def test_cube_mask_covers_the_ratio_of_cells_and_changes_every_block():
    torch.manual_seed(0)
    masks = cube_mask(10, image_size=60, patch_size=10, ratio=0.5, block_steps=4, device=torch.device("cpu"))
    assert masks.shape == (10, 60, 60) and set(masks.unique().tolist()) == {0.0, 1.0}
    cells = masks.reshape(10, 6, 10, 6, 10)
    # every 10 x 10 cell is masked whole or not at all, and 18 of the 36 cells are masked
    assert torch.equal(cells.amax((2, 4)), cells.amin((2, 4)))
    assert cells.amax((2, 4)).sum((1, 2)).tolist() == [18.0] * 10
    assert masks.mean((1, 2)).tolist() == [0.5] * 10
    # blocks of 4 steps share a mask (the last block is 2 steps); consecutive blocks differ
    for block in (range(0, 4), range(4, 8), range(8, 10)):
        assert all(torch.equal(masks[step], masks[block[0]]) for step in block)
    assert not torch.equal(masks[0], masks[4]) and not torch.equal(masks[4], masks[8])


def test_cube_mask_scales_the_grid_up_by_nearest_neighbour():
    torch.manual_seed(1)
    masks = cube_mask(4, image_size=64, patch_size=10, ratio=0.5, block_steps=4, device=torch.device("cpu"))
    # 64 // 10 = 6 cells a side; pixel i lies in cell floor(6 i / 64), as nn.Upsample's nearest mode
    cell_of_pixel = torch.arange(64) * 6 // 64
    first_pixel_of_cell = torch.tensor([int(np.argmax(cell_of_pixel.numpy() == cell)) for cell in range(6)])
    grid = masks[0][first_pixel_of_cell][:, first_pixel_of_cell]
    assert grid.sum().item() == 18
    assert torch.equal(masks[0], grid[cell_of_pixel][:, cell_of_pixel])


@pytest.fixture
def config(tiny_config):
    return tiny_config("hrssm")


@pytest.fixture
def model(config):
    torch.manual_seed(0)
    world_model = WorldModel.from_config(config, action_dim=2)
    assert isinstance(world_model, HRSSMWorldModel)
    return world_model


def test_only_the_online_branch_sees_masked_frames(tiny_config, make_batch):
    torch.manual_seed(0)
    model = WorldModel.from_config(tiny_config("hrssm", **{"hrssm.patch_size": 16}), action_dim=2)  # 4 x 4 cells of 16 px
    seen = {}
    model.encoder.register_forward_pre_hook(lambda module, inputs: seen.update(online=inputs[0]))
    model.target_encoder.register_forward_pre_hook(lambda module, inputs: seen.update(target=inputs[0]))
    batch = make_batch(steps=6)
    model.losses(batch, agent_step=0)
    frames = preprocess(batch.frames)
    torch.testing.assert_close(seen["target"], frames[1:], rtol=0, atol=0)  # the filtered frames, unmasked
    online = seen["online"]
    assert online.shape == frames.shape
    # a uint8 pixel is never exactly 0 in [-1, 1]: the zeros are the masked pixels, the rest untouched
    masked = online == 0
    assert torch.equal(online[~masked], frames[~masked])
    assert masked.float().mean((1, 2, 3, 4)).tolist() == [0.5] * 6
    # one mask per step for every sequence and channel, the same over blocks of 4 steps
    assert torch.equal(masked, masked[:, :1, :1].expand_as(masked))
    assert torch.equal(masked[0], masked[3]) and not torch.equal(masked[3], masked[4])


# ---- the target and the terms ------------------------------------------------------------------


def test_preset_has_hrssms_settings():
    config = resolve_config("hrssm", "dmc_distracted:walker-walk")
    hrssm = config.hrssm
    assert hrssm.enabled and (hrssm.mask_ratio, hrssm.patch_size, hrssm.mask_block_steps) == (0.5, 10, 4)
    assert (hrssm.encoder_tau, hrssm.rssm_tau, hrssm.bisimulation_discount, hrssm.projection_size) == (0.05, 0.05, 0.99, 32)
    assert config.active_losses() == ["reward", "kl", "latent_reconstruction", "bisimulation"]
    # DreamerV3's KL: 0.5 on the prior side and 0.1 on the posterior side, 1 free nat per step
    alpha = config.kl.balance_ratio / (config.kl.balance_ratio + 1.0)
    assert config.kl.weight * alpha == pytest.approx(0.5) and config.kl.weight * (1 - alpha) == pytest.approx(0.1)
    assert config.kl.free_nats == 1.0 and config.kl.schedule == "constant" and config.world.branches[0].kl_free_nats_over == "step"
    assert (config.schedule.batch_size, config.schedule.sequence_length, config.behavior.gamma) == (16, 64, 0.997)


def test_the_objective_sums_the_terms_and_the_target_is_not_trained(config, model, make_batch):
    output = model.losses(make_batch(), agent_step=0)
    assert set(output.losses) == {"reward", "kl", "latent_reconstruction", "bisimulation"} == set(config.active_losses())
    assert all(torch.isfinite(value) for value in output.losses.values())
    trained = {id(parameter) for parameter in model.model_parameters()}
    targets = model.target_parameters()
    assert targets and not any(id(parameter) in trained for parameter in targets)
    weighted_total(output.losses, config.loss.scales).backward()
    assert all(parameter.grad is None for parameter in targets)
    assert model.projection.weight.grad is not None and model.projection.weight.grad.any()


def _reached(part, loss):
    parameters = [parameter for parameter in part.parameters() if parameter.requires_grad]
    grads = torch.autograd.grad(loss, parameters, retain_graph=True, allow_unused=True)
    return any(grad is not None and grad.any() for grad in grads)


@pytest.mark.parametrize(
    ("term", "reaches", "never_reaches"),
    [
        ("latent_reconstruction", ["encoder", "projection", "rssm.posterior_net", "rssm.gru"], ["reward_head", "rssm.prior_net"]),
        ("bisimulation", ["encoder", "rssm.posterior_net", "rssm.gru"], ["reward_head", "projection", "rssm.prior_net"]),
        ("reward", ["reward_head", "encoder"], ["projection"]),
        ("kl", ["rssm.prior_net", "encoder"], ["reward_head", "projection"]),
    ],
)
def test_each_term_reaches_only_its_parameters(tiny_config, make_batch, term, reaches, never_reaches):
    torch.manual_seed(0)
    # no free nats: the KL of a fresh tiny model is under 1 nat, and the clip would hide where it reaches
    model = WorldModel.from_config(tiny_config("hrssm", **{"kl.free_nats": 0.0}), action_dim=2)
    # the two-hot reward head's output layer starts at zero, so at initialisation no gradient flows
    # back through it: give it weights, as after the first steps
    torch.nn.init.normal_(model.reward_head.net[-1].weight)
    loss = model.losses(make_batch(), agent_step=0).losses[term]
    for name in reaches:
        assert _reached(model.get_submodule(name), loss), f"{term} should reach {name}"
    for name in never_reaches:
        assert not _reached(model.get_submodule(name), loss), f"{term} should not reach {name}"


def test_ema_update_moves_the_target_by_tau():
    online, target = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    before = [parameter.detach().clone() for parameter in target.parameters()]
    ema_update_(online, target, 0.05)
    for moved, old, source in zip(target.parameters(), before, online.parameters()):
        torch.testing.assert_close(moved, 0.05 * source + 0.95 * old)


def test_every_gradient_step_moves_each_target_by_its_tau_toward_the_trained_network(tiny_config, make_batch):
    torch.manual_seed(0)
    agent = Agent(tiny_config("hrssm", **{"hrssm.rssm_tau": 0.2}), 2, torch.device("cpu"))
    model = agent.world_model
    pairs = [(model.encoder, model.target_encoder, 0.05), (model.rssm, model.target_rssm, 0.2), (model.projection, model.target_projection, 0.2)]
    before = [[parameter.detach().clone() for parameter in target.parameters()] for _, target, _ in pairs]
    online_before = [parameter.detach().clone() for parameter in model.encoder.parameters()]
    agent.train_step(make_batch(), agent_step=0)
    assert any(not torch.equal(old, new) for old, new in zip(online_before, model.encoder.parameters()))  # the model step ran
    for (online, target, tau), old_parameters in zip(pairs, before):
        for moved, old, source in zip(target.parameters(), old_parameters, online.parameters()):
            torch.testing.assert_close(moved, tau * source.detach() + (1 - tau) * old)


def test_target_posterior_reads_the_online_belief_and_starts_imagination(tiny_config, make_batch):
    batch = make_batch()
    starts = {}
    for imagine_from in ("target", "online"):
        torch.manual_seed(0)
        model = WorldModel.from_config(tiny_config("hrssm", **{"hrssm.imagine_from": imagine_from}), action_dim=2)
        output = model.losses(batch, agent_step=0)
        starts[imagine_from] = (model.imagination_start(output)["main"], output)
    target_start, target_output = starts["target"]
    online_start, online_output = starts["online"]
    online = target_output.rollouts["main"]
    torch.testing.assert_close(target_start.belief, online.belief.flatten(0, 1))
    torch.testing.assert_close(target_start.state, target_output.target_state.flatten(0, 1))
    torch.testing.assert_close(online_start.state, online_output.rollouts["main"].state.flatten(0, 1))
    assert not torch.equal(target_start.state, online_start.state)


def test_acting_filters_the_unmasked_frame_with_the_online_networks(config):
    torch.manual_seed(0)
    agent = Agent(config, 2, torch.device("cpu"))
    calls = []
    agent.world_model.target_encoder.register_forward_pre_hook(lambda module, inputs: calls.append("target"))
    agent.world_model.encoder.register_forward_pre_hook(lambda module, inputs: calls.append(bool((inputs[0] == 0).any())))
    frame = np.random.default_rng(0).integers(0, 256, (3, 64, 64), dtype=np.uint8)
    agent.act(frame, agent.initial_policy_state(), explore=False)
    assert calls == [False]  # the online encoder once, on a frame without masked (zero) pixels


@pytest.mark.parametrize(
    ("method", "overrides", "message"),
    [
        ("minco", {"hrssm.mask_ratio": 0.75}, "the hrssm settings need hrssm.enabled"),
        (
            "hrssm",
            {"world.branches": [{"name": "a"}, {"name": "b"}], "world.reward_branches": ["a"], "world.policy_branches": ["a"]},
            "world.branches holds only the online branch",
        ),
        ("hrssm", {"augmentation.views": 2}, "hrssm.enabled needs augmentation.views=1"),
        ("hrssm", {"hrssm.patch_size": 65}, "larger than env.image_size"),
        ("hrssm", {"loss.probe_decoder": True}, "takes loss.representation=none and loss.probe_decoder=false"),
        ("hrssm", {"hrssm.mask_ratio": 1.0}, "hrssm.mask_ratio"),
        ("hrssm", {"dreamer_v3.return_percentiles": [0.95, 0.05]}, "return_percentiles must be 0 <= low < high <= 1"),
    ],
)
def test_contradictory_settings_are_refused(method, overrides, message):
    with pytest.raises(ConfigError, match=message):
        resolve_config(method, "toy:reach", 0, overrides)


def test_other_methods_configs_leave_the_hrssm_section_out():
    assert "hrssm" not in resolve_config("minco", "toy:reach").to_dict()
    assert resolve_config("hrssm", "toy:reach").to_dict()["hrssm"]["enabled"] is True



# ---- the DreamerV3 backbone part: return normalisation -------------------------------------------


def test_return_percentiles_are_an_ema_of_the_batchs_quantiles():
    returns = torch.arange(101.0).reshape(1, 101)  # its 5th and 95th percentiles are 5 and 95
    fractions = torch.tensor([0.05, 0.95])
    first = L.ema_return_percentiles(torch.zeros(2), returns, fractions, rate=0.01)
    torch.testing.assert_close(first, torch.tensor([0.05, 0.95]))
    assert L.return_scale(first).item() == 1.0  # a spread under 1 is not scaled up
    later = L.ema_return_percentiles(torch.tensor([1.0, 11.0]), returns, fractions, rate=0.01)
    torch.testing.assert_close(later, torch.tensor([0.01 * 5 + 0.99 * 1, 0.01 * 95 + 0.99 * 11]))
    assert L.return_scale(later).item() == pytest.approx(11.84 - 1.04)


def test_normalised_actor_loss_is_the_scaled_advantage_plus_the_entropy_bonus():
    returns = torch.tensor([[2.0, 4.0]], requires_grad=True)
    values = torch.tensor([[1.0, 1.0]], requires_grad=True)
    entropy = torch.tensor([[0.5, 1.5]])
    # advantages 1 and 3, divided by 2, averaged: 1; entropy bonus 0.1 * 1
    loss = L.normalised_actor_loss(returns, values, torch.tensor(2.0), entropy, entropy_scale=0.1)
    assert loss.item() == pytest.approx(-1.1)
    loss.backward()
    torch.testing.assert_close(returns.grad, torch.full((1, 2), -0.25))
    torch.testing.assert_close(values.grad, torch.full((1, 2), 0.25))  # the baseline's gradient is kept


def test_the_hrssm_actor_normalises_its_returns_and_saves_the_percentiles(config, make_batch):
    assert config.dreamer_v3.return_normalisation
    torch.manual_seed(0)
    agent = Agent(config, 2, torch.device("cpu"))
    assert torch.equal(agent.behavior.return_scale.percentiles, torch.zeros(2))
    output = agent.world_model.losses(make_batch(), agent_step=0)
    start = agent.world_model.imagination_start(output)
    imagination = agent.behavior.actor_loss(agent.world_model, agent.world_model.model_parameters(), start)
    expected = 0.01 * torch.quantile(imagination.returns.detach().flatten(), torch.tensor([0.05, 0.95]))
    torch.testing.assert_close(agent.behavior.return_scale.percentiles, expected)
    assert "behavior.return_scale.percentiles" in agent.state_dict()
    # off in every other method, whose checkpoints keep their keys
    other = Agent(resolve_config("dreamer", "toy:reach", 0, {"network.belief_size": 8, "network.hidden_size": 8}), 2, torch.device("cpu"))
    assert other.behavior.return_scale is None and "dreamer_v3" not in other.config.to_dict()


# ---- selectable like the other methods ----------------------------------------------------------


def test_minco_config_prints_the_hrssm_section():
    outcome = CliRunner().invoke(app, ["config", "hrssm", "dmc_distracted:walker-walk"])
    assert outcome.exit_code == 0, outcome.output
    assert "method: hrssm" in outcome.output and "bisimulation_discount: 0.99" in outcome.output


def test_a_recipe_expands_hrssm_jobs(tmp_path):
    path = tmp_path / "r.yaml"
    path.write_text(textwrap.dedent("""
        methods: [hrssm]
        tasks: [toy:reach]
        seeds: 2
        overrides: {hrssm.mask_ratio: 0.25}
        """).lstrip())
    jobs = expand(load_recipe(path)).jobs
    assert [job.method for job in jobs] == ["hrssm", "hrssm"]
    assert all(job.config["hrssm"]["enabled"] and job.config["hrssm"]["mask_ratio"] == 0.25 for job in jobs)


def test_the_trainer_bench_times_hrssm():
    (timing,) = time_trainer(["hrssm"], batch_size=2, sequence_length=6, steps=1, device="cpu", action_dim=2)
    assert timing.method == "hrssm" and timing.seconds_per_gradient_step > 0


# ---- runs -------------------------------------------------------------------------------------



def test_trains_on_toy_reach_with_finite_losses(config, tmp_path):
    summary = train(config, tmp_path)
    assert summary["status"] == "done"
    finite_train_lines(tmp_path, {"loss/reward", "loss/kl", "loss/latent_reconstruction", "loss/bisimulation", "loss/actor", "loss/value"})


def test_resume_after_a_kill_matches_the_uninterrupted_run(config, tmp_path, killed_and_resumed):
    train(config, tmp_path / "straight")
    assert killed_and_resumed(config, tmp_path / "crashed") == run_records(tmp_path / "straight")
    checkpoint = torch.load(tmp_path / "crashed" / "checkpoint" / "state.pt", weights_only=False)
    assert any(name.startswith("world_model.target_encoder.") for name in checkpoint["agent"])
