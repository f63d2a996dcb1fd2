"""rlrn_model/confidence.py: the paper's e_ij and the GAT formula on a hand-built 3-agent graph, masking."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rlrn_model.confidence import ConfidenceGraph, current_positions, masked_softmax, proximity_weights


def test_proximity_weights_match_the_paper():
    pos = torch.tensor([[[0.0, 0.0], [0.0, 4.0], [3.0, 4.0], [0.0, 12.0]]])
    e = proximity_weights(pos, 10.0)[0]
    assert e.shape == (4, 4)
    assert e[0, 1].item() == pytest.approx(0.6)  # d = 4 m
    assert e[0, 2].item() == pytest.approx(0.5)  # d = 5 m
    assert e[1, 2].item() == pytest.approx(0.7)  # d = 3 m
    assert e[0, 3].item() == 0.0  # d = 12 m > D
    assert e[1, 3].item() == pytest.approx(0.2)  # d = 8 m
    assert torch.all(torch.diagonal(e) == 1.0)
    assert torch.allclose(e, e.T)


def test_masked_softmax_gives_padded_keys_zero_weight():
    scores = torch.tensor([[[[1.0, 2.0, 50.0]]]])
    w = masked_softmax(scores, torch.tensor([[True, True, False]]))
    assert w[0, 0, 0, 2].item() == 0.0
    assert w[0, 0, 0, :2].tolist() == pytest.approx([1 / (1 + math.e), math.e / (1 + math.e)])


def _hand_gat(z, pos, wk, wq, wv, heads, d, radius):
    """alpha_ij = softmax_j(f_k(z_i).f_q(z_j)/sqrt(d)) * e_ij; k_i = ||_w sum_j f_v^w(z_j) alpha_ij^w, by loops."""
    n = len(z)
    k_out = np.zeros((n, heads * d))
    alpha = np.zeros((heads, n, n))
    for w in range(heads):
        sl = slice(w * d, (w + 1) * d)
        for i in range(n):
            s = np.array([(z[i] @ wk[:, sl]) @ (z[j] @ wq[:, sl]) / math.sqrt(d) for j in range(n)])
            soft = np.exp(s - s.max()) / np.exp(s - s.max()).sum()
            for j in range(n):
                dij = np.linalg.norm(pos[i] - pos[j])
                e = 1.0 if i == j else (max(0.0, (radius - dij) / radius))
                alpha[w, i, j] = soft[j] * e
                k_out[i, sl] += (z[j] @ wv[:, sl]) * alpha[w, i, j]
    return k_out, alpha


def test_gat_on_a_hand_built_three_agent_graph(tiny_model_cfg):
    torch.manual_seed(0)
    gat = ConfidenceGraph(tiny_model_cfg, in_dim=3)
    with torch.no_grad():
        for lin in (gat.f_k, gat.f_q, gat.f_v):
            lin.bias.zero_()
    heads, d = gat.heads, gat.head_dim
    z = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -1.0], [0.3, -0.2, 2.0]])
    pos = np.array([[0.0, 0.0], [0.0, 6.0], [8.0, 6.0]])  # d01 = 6 (e = 0.4), d02 = 10 (e = 0), d12 = 8 (e = 0.2)
    k, alpha = gat(torch.tensor(z, dtype=torch.float32)[None], torch.tensor(pos, dtype=torch.float32)[None],
                   torch.ones(1, 3, dtype=torch.bool))
    want_k, want_alpha = _hand_gat(z, pos, gat.f_k.weight.detach().double().numpy().T,
                                   gat.f_q.weight.detach().double().numpy().T,
                                   gat.f_v.weight.detach().double().numpy().T, heads, d, 10.0)
    assert k.shape == (1, 3, heads * d) and alpha.shape == (1, heads, 3, 3)
    assert alpha[0].detach().numpy() == pytest.approx(want_alpha, abs=1e-6)
    assert k[0].detach().numpy() == pytest.approx(want_k, abs=1e-5)
    assert torch.all(alpha[0, :, 0, 2] == 0) and torch.all(alpha[0, :, 2, 0] == 0)  # 10 m apart: e = 0


def test_padding_changes_nothing_and_padded_rows_are_zero(tiny_model_cfg):
    torch.manual_seed(0)
    gat = ConfidenceGraph(tiny_model_cfg)
    z = torch.randn(2, 3, tiny_model_cfg.behaviour_dim)
    pos = torch.randn(2, 3, 2) * 4
    mask = torch.ones(2, 3, dtype=torch.bool)
    k, alpha = gat(z, pos, mask)
    zp = torch.cat([z, torch.randn(2, 2, z.shape[-1]) * 100], 1)
    posp = torch.cat([pos, torch.zeros(2, 2, 2)], 1)  # padding sits on the ego: e would be 1 if not masked
    maskp = torch.cat([mask, torch.zeros(2, 2, dtype=torch.bool)], 1)
    kp, alphap = gat(zp, posp, maskp)
    assert torch.allclose(k, kp[:, :3], atol=1e-6)
    assert torch.all(kp[:, 3:] == 0)
    assert torch.all(alphap[..., 3:] == 0)


def test_nan_in_padded_history_does_not_leak(tiny_model_cfg):
    hist = torch.zeros(1, 3, 4, 5)
    hist[0, 1, -1, :2] = torch.tensor([1.0, 2.0])
    hist[0, 2] = float("nan")
    mask = torch.tensor([[True, True, False]])
    pos = current_positions(hist, mask)
    assert pos.tolist() == [[[0.0, 0.0], [1.0, 2.0], [0.0, 0.0]]]
    k, _ = ConfidenceGraph(tiny_model_cfg)(torch.randn(1, 3, tiny_model_cfg.behaviour_dim), pos, mask)
    assert torch.isfinite(k).all()
