import numpy as np
import pytest
import torch

from chute_mapper.learning.qnet import BanditNet, NetShape, SharedQNet, bandit_values, joint_q, q_values


def test_one_shared_network_scores_every_agent():
    shape = NetShape(n_agents=5, n_features=8, n_actions=3, embed_dim=4, hidden=(16,))
    net = SharedQNet(shape)
    x = torch.randn(7, 5, 8)
    q = net(x)
    assert q.shape == (7, 5, 3)
    # same features, different identities -> different values (the embedding tells agents apart)
    same = torch.zeros(1, 5, 8)
    out = net(same)[0]
    assert not torch.allclose(out[0], out[1])
    # parameter count does not grow with copies: one body for all agents
    n_params = sum(p.numel() for p in net.body.parameters())
    assert n_params == (4 + 8) * 16 + 16 + 16 * 3 + 3


def test_joint_q_is_the_vdn_sum():
    q = torch.tensor([[[1.0, 2.0], [3.0, 5.0]]])
    assert joint_q(q, torch.tensor([[1, 0]])).item() == pytest.approx(5.0)
    assert joint_q(q, torch.tensor([[0, 1]])).item() == pytest.approx(6.0)


def test_bandit_predicts_one_value_per_group():
    shape = NetShape(n_agents=4, n_features=8, n_actions=11, embed_dim=4, hidden=(8,))
    cb = BanditNet(shape, n_groups=21)
    out = cb(torch.randn(3, 4, 8), torch.randint(0, 11, (3, 4)))
    assert out.shape == (3, 21)
    a = torch.zeros(1, 4, dtype=torch.long)
    b = a.clone()
    b[0, 2] = 7
    x = torch.randn(1, 4, 8)
    assert not torch.allclose(cb(x, a), cb(x, b))  # the joint action is part of the context


def test_numpy_calls_match_the_networks_and_keep_the_asked_dtype():
    """q_values / bandit_values: the one numpy -> torch -> numpy call, single context or batch."""
    torch.manual_seed(0)
    shape = NetShape(n_agents=4, n_features=8, n_actions=3, embed_dim=4, hidden=(8,))
    net, cb = SharedQNet(shape), BanditNet(shape, n_groups=5)
    x = np.random.default_rng(0).normal(size=(2, 4, 8))  # float64 in: the networks run in float32
    a = np.array([[0, 1, 2, 0], [2, 2, 0, 1]])
    with torch.no_grad():
        want_q = net(torch.from_numpy(x.astype(np.float32))).numpy()
        want_p = cb(torch.from_numpy(x.astype(np.float32)), torch.from_numpy(a)).numpy()
    q1, qb, q32 = q_values(net, x[0]), q_values(net, x), q_values(net, x, dtype=np.float32)
    assert q1.dtype == np.float64 and q1.shape == (4, 3) and np.array_equal(q1, want_q[0].astype(np.float64))
    assert qb.shape == (2, 4, 3) and np.array_equal(qb, want_q.astype(np.float64))
    assert q32.dtype == np.float32 and np.array_equal(q32, want_q)
    p1 = bandit_values(cb, x[1], a[1])
    assert p1.shape == (5,) and p1.dtype == np.float64 and np.array_equal(p1, want_p[1].astype(np.float64))
    assert np.array_equal(bandit_values(cb, x, a, dtype=np.float32), want_p)
