"""Distillation: value equals torch's KL, gradient reaches only the student, zero when nothing is
relevant or lambda = 0, and lambda from the config is applied in the update."""
import copy

import pytest
import torch
from torch.distributions import Independent, Normal, kl_divergence

from auxdistill.distill import distill_loss
from tests.trainer.conftest import make_runner, params, same_params, tiny_cfg


def test_equals_torch_kl_divergence_on_random_inputs():
    torch.manual_seed(0)
    T, B, N, A = 4, 3, 5, 10
    sm, sl = torch.randn(T, B, A), torch.randn(T, B, A) * 0.3
    tm, tl = torch.randn(T, B, N, A), torch.randn(T, B, N, A) * 0.3
    w = (torch.rand(T, B, N) > 0.5).float()
    w[0, 0] = 0.0  # at least one step with nothing relevant
    got = distill_loss(sm, sl, tm, tl, w, kl_reduction="sum")
    p = Independent(Normal(sm.unsqueeze(-2).expand_as(tm), sl.exp().unsqueeze(-2).expand_as(tm)), 1)
    q = Independent(Normal(tm, tl.exp()), 1)
    kl = kl_divergence(p, q)  # [T, B, N], summed over the action dims
    relevant = (w.sum(-1) > 0).float().sum()
    torch.testing.assert_close(got, (w * kl).sum() / relevant)


def test_gradient_reaches_only_the_student():
    torch.manual_seed(1)
    sm = torch.randn(6, 10, requires_grad=True)
    tm = torch.randn(6, 2, 10, requires_grad=True)
    ls = torch.zeros(10, requires_grad=True)
    loss = distill_loss(sm, ls.expand(6, 10), tm, ls.expand(6, 2, 10), torch.ones(6, 2), kl_reduction="mean")
    loss.backward()
    assert sm.grad is not None and sm.grad.abs().sum() > 0
    assert tm.grad is None


def test_zero_when_no_step_is_relevant():
    sm, tm = torch.randn(5, 10, requires_grad=True), torch.randn(5, 3, 10)
    loss = distill_loss(sm, torch.zeros(5, 10), tm, torch.zeros(5, 3, 10), torch.zeros(5, 3), kl_reduction="mean")
    assert loss.item() == 0.0
    loss.backward()
    assert sm.grad.abs().sum() == 0


def _runner_with_rollout(tmp_path, lam, extra=()):
    cfg = tiny_cfg([f"method.distill_coef={lam}", *extra])
    r = make_runner(cfg, tmp_path / f"lam{lam}")
    r._open_stage(0)
    r._rollout()
    r.algo.compute_returns(r.storage)
    return cfg, r


def _first_batch(r):
    return r.storage.batch(next(r.storage.minibatch_indices(1, torch.Generator().manual_seed(0))))


@pytest.mark.parametrize("plan,obs", [("all_picked", "state"), ("random", "state"), ("random", "depth")])
def test_algorithm_teacher_branch_gets_no_gradient(tmp_path, plan, obs):
    """The distill term and its parameter gradient equal those of KL(student || constant teacher)
    with the teacher computed in full (every aux task on every main-task step, encoder re-run):
    the pruned teacher pass (relevant pairs only, the student's LSTM inputs reused) is exact."""
    extra = ["obs=depth", "obs.camera_size=16", "policy.visual_base_width=4"] if obs == "depth" else []
    _, r = _runner_with_rollout(tmp_path, 0.5, extra)
    batch = _first_batch(r)
    model = r.model
    assert (model.encoder is not None) == (obs == "depth")
    if plan == "all_picked":  # place is relevant on every main-task step
        batch.plan_picked[:] = True
    else:  # plan states varying along time and across columns: different pairs per column
        g = torch.Generator().manual_seed(3)
        batch.plan_receptacle.copy_(torch.randint(0, 3, batch.plan_receptacle.shape, generator=g))
        batch.plan_picked.copy_(torch.rand(batch.plan_picked.shape, generator=g) > 0.5)
        batch.plan_opened.copy_(torch.rand(batch.plan_opened.shape, generator=g) > 0.5)
    model.zero_grad()
    x = model.embed_seq(batch.obs)
    feat, _ = model.unroll(x, batch.hidden, batch.starts)
    mean = model.action_mean(feat)
    d = r.algo._distill(batch, x, mean)
    assert d.item() > 0
    d.backward()
    g_algo = {n: p.grad.clone() for n, p in model.named_parameters() if p.grad is not None}

    # Reference: teacher computed separately, as constants.
    ref = copy.deepcopy(model)
    with torch.no_grad():
        m = batch.is_main
        tmeans = []
        for oid in r.aux_onehot_ids:
            obs = {k: v[:, m].clone() for k, v in batch.obs.items()}
            obs["task_onehot"].zero_()
            obs["task_onehot"][..., oid] = 1.0
            tf, _ = ref.forward_seq(obs, (batch.hidden[0][:, m], batch.hidden[1][:, m]), batch.starts[:, m])
            tmeans.append(ref.action_mean(tf))
        tmean = torch.stack(tmeans, dim=-2)
    ref.zero_grad()
    feat2, _ = ref.forward_seq(batch.obs, batch.hidden, batch.starts)
    mean2 = ref.action_mean(feat2)[:, m]
    w = r.relevance(batch.plan_receptacle[:, m], batch.plan_picked[:, m], batch.plan_opened[:, m])
    d2 = distill_loss(mean2, ref.log_std.expand_as(mean2), tmean, ref.log_std.detach().expand_as(tmean), w,
                      kl_reduction=r.algo.distill_kl_reduction)
    torch.testing.assert_close(d, d2)
    d2.backward()
    for n, p in ref.named_parameters():
        if p.grad is not None:
            torch.testing.assert_close(g_algo[n], p.grad, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("lam", [0.0, 0.37])
def test_lambda_from_config_is_applied_in_the_loss(tmp_path, lam):
    cfg, r = _runner_with_rollout(tmp_path, lam)
    assert r.algo.distill_coef == cfg.method.distill_coef == lam
    batch = _first_batch(r)
    batch.plan_picked[:] = True  # place is relevant on every main-task step
    terms, _ = r.algo.loss(batch)
    p = cfg.ppo
    rl = terms["policy"] + p.value_coef * terms["value"] - p.entropy_coef * terms["entropy"]
    if lam == 0.0:
        assert terms["distill"].item() == 0.0
    else:
        assert terms["distill"].item() > 0
    torch.testing.assert_close(terms["total"], rl + lam * terms["distill"])


def test_mean_reduction_divides_the_kl_by_the_action_size():
    """Equal per-dimension KL k on every relevant step: the full KL is A k, its mean k."""
    A, k = 10, 0.125  # means 0.5 apart at unit std: KL per dimension 0.5^2 / 2
    sm, tm = torch.zeros(4, A), torch.full((4, 2, A), 0.5)
    w = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])
    full = distill_loss(sm, torch.zeros(4, A), tm, torch.zeros(4, 2, A), w, kl_reduction="sum")
    mean = distill_loss(sm, torch.zeros(4, A), tm, torch.zeros(4, 2, A), w, kl_reduction="mean")
    assert full.item() == pytest.approx(A * k) and mean.item() == pytest.approx(k)


def test_the_configured_kl_reduction_reaches_the_loss(tmp_path):
    terms = {}
    for reduction in ("sum", "mean"):
        _, r = _runner_with_rollout(tmp_path / reduction, 0.5, [f"method.distill_kl_reduction={reduction}"])
        batch = _first_batch(r)
        batch.plan_picked[:] = True
        terms[reduction] = r.algo.loss(batch)[0]["distill"].item()
    assert terms["sum"] > 0 and terms["mean"] == pytest.approx(terms["sum"] / 10, rel=1e-5)


def test_lambda_changes_the_update(tmp_path):
    """Same seed, same data: one update with lambda = 0 and one with lambda = 1 differ."""
    out = {}
    for lam in (0.0, 1.0):
        cfg = tiny_cfg([f"method.distill_coef={lam}", "scale.total_steps=96"])
        r = make_runner(cfg, tmp_path / f"u{lam}")
        r.run()
        out[lam] = params(r.model)
    assert not same_params(out[0.0], out[1.0])


@pytest.mark.parametrize("micro", [1, 4])
def test_micro_batches_make_the_same_update(tmp_path, micro):
    """ppo.micro_batch_envs splits each minibatch (6 envs here) into passes of that many envs;
    the accumulated gradients, so the parameters after the update and the logged loss terms
    (distillation included, averaged over the minibatch's relevant steps), match one pass."""
    out = {}
    for m in (None, micro):
        cfg, r = _runner_with_rollout(tmp_path / str(m), 0.5, [f"ppo.micro_batch_envs={'null' if m is None else m}"])
        r.storage.plan_picked[:, ::2] = True  # place relevant in half the envs
        passes = []
        loss = r.algo.loss
        r.algo.loss = lambda batch, *a: passes.append(batch.starts.shape[1]) or loss(batch, *a)
        metrics = r.algo.update(r.storage)
        out[m] = (params(r.model), metrics, passes)
    (p1, m1, passes1), (p2, m2, passes2) = out[None], out[micro]
    per_minibatch = r.storage.B // cfg.ppo.num_minibatches
    assert passes1 == [per_minibatch] * (cfg.ppo.epochs * cfg.ppo.num_minibatches)
    parts = [micro] * (per_minibatch // micro) + ([per_minibatch % micro] if per_minibatch % micro else [])
    assert passes2 == parts * (cfg.ppo.epochs * cfg.ppo.num_minibatches)
    assert m1["distill"] > 0
    for k in p1:
        torch.testing.assert_close(p2[k], p1[k], rtol=1e-5, atol=1e-6)
    for k in ("policy", "value", "entropy", "distill", "total", "approx_kl", "clip_fraction", "grad_norm"):
        assert m2[k] == pytest.approx(m1[k], rel=1e-4, abs=1e-6), k


def test_a_non_finite_part_stops_the_update_before_its_step(tmp_path):
    """A NaN in one part of a micro-batched minibatch is reported as such, and that minibatch's
    gradients never reach the parameters (earlier minibatches may have stepped)."""
    from auxdistill.algorithm import NonFiniteLossError

    _, r = _runner_with_rollout(tmp_path, 0.5, ["ppo.micro_batch_envs=2"])
    r.storage.log_probs[:, 5] = float("nan")  # one env column: one part of one minibatch
    with pytest.raises(NonFiniteLossError, match="loss term .* is nan at update 1"):
        r.algo.update(r.storage)
    assert all(torch.isfinite(v).all() for v in params(r.model).values())
