"""GAE by hand: per-slot discount, bootstrap on truncation (from the final observation's value),
no bootstrap on termination, no leakage across episode boundaries."""
import torch

from auxdistill.losses import gae


def test_gae_hand_computed_truncation_and_termination():
    # 3 steps x 3 slots. Slot 0: no episode end. Slot 1: truncated at t=1 (final obs value 5),
    # a new episode starts at t=2. Slot 2: terminated at t=1.
    r = torch.tensor([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [3.0, 3.0, 3.0]])
    v = torch.tensor([[0.5, 0.5, 0.5], [1.0, 1.0, 1.0], [1.5, 1.5, 1.5]])
    last = torch.tensor([2.0, 2.0, 2.0])
    term = torch.zeros(3, 3, dtype=torch.bool)
    trunc = torch.zeros(3, 3, dtype=torch.bool)
    trunc[1, 1] = True
    term[1, 2] = True
    final = torch.zeros(3, 3)
    final[1, 1] = 5.0
    gamma = torch.tensor([0.9, 0.5, 0.8])
    lam = 0.5
    adv, ret = gae(r, v, last, term, trunc, final, gamma, lam)

    # slot 0 (gamma 0.9): deltas d2 = 3 + .9*2 - 1.5 = 3.3; d1 = 2 + .9*1.5 - 1 = 2.35;
    # d0 = 1 + .9*1 - .5 = 1.4. A2 = 3.3; A1 = 2.35 + .45*3.3 = 3.835; A0 = 1.4 + .45*3.835
    exp0 = [1.4 + 0.45 * 3.835, 3.835, 3.3]
    # slot 1 (gamma .5): d2 = 3 + .5*2 - 1.5 = 2.5 (new episode); d1 = 2 + .5*5 - 1 = 3.5
    # (bootstrap from the final obs, no GAE carry from t=2); d0 = 1 + .5*1 - .5 = 1.
    # A1 = 3.5; A0 = 1 + .25*3.5 = 1.875
    exp1 = [1.875, 3.5, 2.5]
    # slot 2 (gamma .8): d2 = 3 + .8*2 - 1.5 = 3.1; d1 = 2 - 1 = 1 (terminated: no bootstrap);
    # d0 = 1 + .8*1 - .5 = 1.3; A0 = 1.3 + .4*1 = 1.7
    exp2 = [1.7, 1.0, 3.1]
    expected = torch.tensor([exp0, exp1, exp2]).T
    torch.testing.assert_close(adv, expected)
    torch.testing.assert_close(ret, expected + v)



def test_step_that_terminates_at_the_horizon_does_not_bootstrap():
    # 2 steps x 2 slots; at t=1 both slots end with reward 10 and a final obs of value 100.
    # Slot 0 only hit the horizon (bootstraps), slot 1 also terminated (success on the last
    # step: both flags set, as ManiSkill's time limit sets them).
    r = torch.tensor([[0.0, 0.0], [10.0, 10.0]])
    v = torch.zeros(2, 2)
    term = torch.tensor([[False, False], [False, True]])
    trunc = torch.tensor([[False, False], [True, True]])
    final = torch.tensor([[0.0, 0.0], [100.0, 100.0]])
    adv, _ = gae(r, v, torch.zeros(2), term, trunc, final, 0.9, 1.0)
    torch.testing.assert_close(adv[1], torch.tensor([10.0 + 0.9 * 100.0, 10.0]))
    torch.testing.assert_close(adv[0], 0.9 * adv[1])

def test_gae_lambda_one_gives_discounted_returns():
    T = 5
    r = torch.arange(1.0, T + 1).unsqueeze(1)
    v = torch.zeros(T, 1)
    z = torch.zeros(T, 1, dtype=torch.bool)
    adv, ret = gae(r, v, torch.zeros(1), z, z, torch.zeros(T, 1), 0.9, 1.0)
    expected = [sum(0.9 ** (k - t) * (k + 1) for k in range(t, T)) for t in range(T)]
    torch.testing.assert_close(ret[:, 0], torch.tensor(expected))
