"""Each loss against values computed by hand on tiny tensors."""

import math

import pytest
import torch

from minco_cli.trainer import losses as L
from minco_cli.trainer.presets import TABLE_II
from minco_cli.trainer.rssm import Gaussian


def test_unit_gaussian_nll_by_hand():
    value = L.unit_gaussian_nll(torch.tensor(1.0), torch.tensor(3.0))
    assert value.item() == pytest.approx(0.5 * 4 + 0.5 * math.log(2 * math.pi))


def test_reconstruction_sums_pixels_and_averages_time_batch():
    prediction = torch.zeros(2, 1, 3, 2, 2)
    target = torch.ones(2, 1, 3, 2, 2)
    per_image = 12 * (0.5 + 0.5 * math.log(2 * math.pi))
    assert L.reconstruction_loss(prediction, target).item() == pytest.approx(per_image)


def test_reward_loss_masks_transitions():
    prediction = torch.tensor([[0.0, 0.0]])
    target = torch.tensor([[2.0, 100.0]])
    mask = torch.tensor([[1.0, 0.0]])
    expected = (0.5 * 4 + 0.5 * math.log(2 * math.pi)) / 2  # mean over both entries, second masked
    assert L.reward_loss(prediction, target, mask).item() == pytest.approx(expected)


def test_gaussian_kl_matches_closed_form():
    posterior = Gaussian(torch.tensor([[1.0, 0.0]]), torch.tensor([[2.0, 1.0]]))
    prior = Gaussian(torch.tensor([[0.0, 0.0]]), torch.tensor([[1.0, 1.0]]))
    # dim 1: log(1/2) + (4 + 1) / 2 - 1/2 ; dim 2: 0
    expected = math.log(0.5) + 2.5 - 0.5
    assert L.gaussian_kl(posterior, prior).item() == pytest.approx(expected)


def _kl_gradients(balance_ratio, free_nats=0.0):
    posterior_mean = torch.tensor([[0.7, -0.3]], requires_grad=True)
    prior_mean = torch.tensor([[0.1, 0.2]], requires_grad=True)
    posterior = Gaussian(posterior_mean, torch.tensor([[0.5, 0.9]]))
    prior = Gaussian(prior_mean, torch.tensor([[1.1, 0.8]]))
    loss, value = L.balanced_kl(posterior, prior, balance_ratio, free_nats)
    loss.backward()
    return posterior_mean.grad, prior_mean.grad, loss, value


def test_kl_balancing_sends_alpha_to_prior_and_one_minus_alpha_to_posterior():
    plain_posterior_grad, plain_prior_grad, _, value = _kl_gradients(None)
    posterior_grad, prior_grad, loss, balanced_value = _kl_gradients(5.0)
    alpha = 5.0 / 6.0
    torch.testing.assert_close(prior_grad, alpha * plain_prior_grad)
    torch.testing.assert_close(posterior_grad, (1 - alpha) * plain_posterior_grad)
    assert loss.item() == pytest.approx(value.item())  # same value, only gradients split
    assert balanced_value.item() == pytest.approx(value.item())


def test_free_nats_stop_gradient_below_threshold():
    posterior_grad, prior_grad, loss, value = _kl_gradients(None, free_nats=10.0)
    assert value.item() < 10.0
    assert loss.item() == pytest.approx(10.0)
    assert torch.count_nonzero(posterior_grad) == 0 and torch.count_nonzero(prior_grad) == 0


@pytest.mark.parametrize("task", sorted(TABLE_II))
def test_tvd_weight_at_start_and_saturation_for_table_ii(task):
    a, b, c = TABLE_II[task]
    assert L.tvd_kl_weight(0, a, b, c) == pytest.approx(min(10.0**-b, c))
    saturation_step = math.ceil((b + math.log10(c)) / a)
    assert L.tvd_kl_weight(saturation_step, a, b, c) == pytest.approx(c)
    assert L.tvd_kl_weight(saturation_step * 10, a, b, c) == c
    assert L.tvd_kl_weight(saturation_step // 2, a, b, c) < c


def test_tvd_weight_walker_walk_by_hand():
    # 10^(8e-5 * 25000 - 5) = 10^-3
    assert L.tvd_kl_weight(25_000, 8e-5, 5.0, 0.15) == pytest.approx(1e-3)


def test_dual_raises_beta_when_kl_exceeds_target_and_lowers_it_otherwise():
    for kl, direction in ((5.0, 1), (1.0, -1)):
        log_beta = torch.nn.Parameter(torch.tensor(math.log(1e-5)))
        optimizer = torch.optim.Adam([log_beta], lr=0.1)
        model_loss, dual_loss = L.dual_kl_losses(torch.tensor(kl), log_beta, target_kl=3.0)
        assert model_loss.item() == pytest.approx(1e-5 * (kl - 3.0), rel=1e-5)
        dual_loss.backward()
        before = log_beta.item()
        optimizer.step()
        assert (log_beta.item() - before) * direction > 0


def test_simsiam_loss_by_hand():
    p1 = torch.tensor([[1.0, 0.0]])
    p2 = torch.tensor([[1.0, 1.0]])
    z1 = torch.tensor([[2.0, 0.0]])
    z2 = torch.tensor([[0.0, 3.0]])
    # cos(p1, z2) = 0, cos(p2, z1) = 1/sqrt(2)
    assert L.simsiam_loss(p1, p2, z1, z2).item() == pytest.approx(-0.5 * (0.0 + 1 / math.sqrt(2)))


def test_simsiam_target_branch_gets_no_gradient_from_its_own_term():
    embedding_1 = torch.randn(4, 8, requires_grad=True)
    embedding_2 = torch.randn(4, 8, requires_grad=True)
    weight = torch.randn(8, 8)
    # only view 1 is predicted: view 2's embedding appears only as the (stopped) target
    loss = L.simsiam_loss(embedding_1 @ weight, (embedding_2 @ weight).detach(), embedding_1, embedding_2)
    loss.backward()
    assert embedding_2.grad is None
    assert embedding_1.grad is not None and embedding_1.grad.abs().sum() > 0


def test_inverse_dynamics_squared_and_gaussian_by_hand():
    mean = torch.tensor([[0.5, 0.0], [9.0, 9.0]])
    std = torch.tensor([[1.0, 2.0], [1.0, 1.0]])
    action = torch.tensor([[1.5, 0.0], [0.0, 0.0]])
    mask = torch.tensor([1.0, 0.0])  # the second transition is masked out
    assert L.inverse_dynamics_nll(mean, std, action, mask, "squared").item() == pytest.approx(0.5)
    gaussian = 0.5 + math.log(2.0) + 2 * 0.5 * math.log(2 * math.pi)
    assert L.inverse_dynamics_nll(mean, std, action, mask, "gaussian").item() == pytest.approx(gaussian)


def _recursive_lambda_return(rewards, values, bootstrap, gamma, lam, t):
    if t == len(rewards):
        return bootstrap
    next_value = values[t + 1] if t + 1 < len(values) else bootstrap
    return rewards[t] + gamma * ((1 - lam) * next_value + lam * _recursive_lambda_return(rewards, values, bootstrap, gamma, lam, t + 1))


def test_lambda_return_matches_plain_recursion():
    torch.manual_seed(0)
    rewards, values, bootstrap = torch.randn(6, 3), torch.randn(6, 3), torch.randn(3)
    returns = L.lambda_returns(rewards, values, bootstrap, 0.99, 0.95)
    for t in range(6):
        expected = _recursive_lambda_return(rewards, values, bootstrap, 0.99, 0.95, t)
        torch.testing.assert_close(returns[t], expected)


def test_lambda_return_limits():
    rewards, values, bootstrap = torch.ones(3, 1), torch.zeros(3, 1), torch.tensor([10.0])
    # lambda = 1: discounted Monte-Carlo return with bootstrap
    mc = L.lambda_returns(rewards, values, bootstrap, 0.5, 1.0)
    assert mc[0].item() == pytest.approx(1 + 0.5 + 0.25 + 0.125 * 10)
    # lambda = 0: one-step TD target r + gamma v'
    td = L.lambda_returns(rewards, values, bootstrap, 0.5, 0.0)
    assert td[0].item() == pytest.approx(1.0) and td[2].item() == pytest.approx(1 + 0.5 * 10)


def test_overshoot_masks_keep_the_rolls_within_an_episode():
    mask = torch.tensor([[1.0], [1.0], [0.0], [1.0], [1.0]])  # frame 2 ends an episode: a_2 is a dummy
    one, two = L.overshoot_masks(mask, 2)
    # latent i rolled k steps takes transitions i+1 .. i+k
    assert one[:, 0].tolist() == [1.0, 0.0, 1.0, 1.0]
    assert two[:, 0].tolist() == [0.0, 0.0, 1.0]
