"""PopArt: per-task statistics, exact preservation of unnormalised outputs for every task."""
import torch

from auxdistill.popart import PopArtHead, popart_sigma, popart_update


def _unnorm_all(head, x):
    K = head.mu.shape[0]
    ids = torch.arange(K).expand(x.shape[0], K)
    return head.denormalize(head(x), ids)


def test_outputs_preserved_for_every_task_across_updates():
    torch.manual_seed(0)
    K, D = 6, 12
    head = PopArtHead(D, K, beta=3e-4)
    x = torch.randn(64, D)
    for step in range(5):
        # Tasks with very different return scales; task 5 never appears (stats must not move).
        ids = torch.randint(0, 5, (300,))
        targets = torch.randn(300) * (1 + 10 * ids.float()) + 3 * ids.float() - 4
        before = _unnorm_all(head, x)
        mu_before = head.mu.clone()
        head.update(targets, ids)
        after = _unnorm_all(head, x)
        torch.testing.assert_close(after, before, rtol=1e-5, atol=1e-5)
        assert head.mu[5] == mu_before[5] and head.count[5] == 0
    assert (head.count[:5] == 5).all()
    assert not torch.allclose(head.sigma[:5], torch.ones(5))  # statistics did move


def test_first_update_takes_batch_statistics_then_ema_with_beta():
    K = 2
    mu, nu, count = torch.zeros(K), torch.ones(K), torch.zeros(K)
    w, b = torch.randn(K, 3), torch.randn(K)
    t = torch.tensor([10.0, 14.0, -1.0, 1.0])
    ids = torch.tensor([0, 0, 1, 1])
    mu, nu, count, w, b = popart_update(mu, nu, count, w, b, t, ids, beta=3e-4)
    torch.testing.assert_close(mu, torch.tensor([12.0, 0.0]))
    torch.testing.assert_close(popart_sigma(mu, nu), torch.tensor([2.0, 1.0]))
    # Second update: bias-corrected step beta / (1 - (1 - beta)^2).
    beta = 3e-4
    step = beta / (1 - (1 - beta) ** 2)
    mu2, *_ = popart_update(mu, nu, count, w, b, torch.tensor([20.0]), torch.tensor([0]), beta)
    assert abs(float(mu2[0]) - ((1 - step) * 12.0 + step * 20.0)) < 1e-5


def test_normalize_denormalize_round_trip():
    torch.manual_seed(1)
    head = PopArtHead(4, 3, beta=3e-4)
    head.update(torch.randn(90) * 7 + 2, torch.arange(3).repeat(30))
    v = torch.randn(50) * 20
    ids = torch.randint(0, 3, (50,))
    torch.testing.assert_close(head.denormalize(head.normalize(v, ids), ids), v, rtol=1e-6, atol=1e-5)
    torch.testing.assert_close(head.normalize(head.denormalize(v, ids), ids), v, rtol=1e-6, atol=1e-5)
