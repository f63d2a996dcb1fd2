"""rlrn_model/policy.py: r_o on the star graph, the scene VAE, the route encoder and the action ranges."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rlrn_model.policy import ActionHead, RelationGraph, RouteEncoder, SceneVAE, squash_action


def test_relation_graph_formula_on_three_agents(tiny_model_cfg):
    torch.manual_seed(0)
    rel = RelationGraph(tiny_model_cfg, in_dim=2)
    for lin in (rel.f_rk, rel.f_rq, rel.f_rv):
        torch.nn.init.zeros_(lin.bias)
    p = torch.tensor([[[1.0, 0.0], [0.5, -1.0], [2.0, 1.0]]])
    pos = torch.tensor([[[0.0, 0.0], [0.0, 5.0], [0.0, 20.0]]])  # e_01 = 0.5, e_02 = 0
    r_o, beta = rel(p, pos, torch.ones(1, 3, dtype=torch.bool))
    h, d = rel.heads, rel.head_dim
    wk, wq, wv = (m.weight.detach().double().numpy().T for m in (rel.f_rk, rel.f_rq, rel.f_rv))
    pn = p[0].double().numpy()
    e0 = np.array([1.0, 0.5, 0.0])
    want = []
    for w in range(h):
        sl = slice(w * d, (w + 1) * d)
        s = np.array([(pn[j] @ wk[:, sl]) @ (pn[0] @ wq[:, sl]) / math.sqrt(d) for j in range(3)])
        soft = np.exp(s - s.max()) / np.exp(s - s.max()).sum()
        want.append(sum((pn[j] @ wv[:, sl]) * soft[j] * e0[j] for j in range(3)))
    assert r_o.shape == (1, h * d) and beta.shape == (1, h, 3)
    assert r_o[0].detach().numpy() == pytest.approx(np.concatenate(want), abs=1e-5)
    assert torch.all(beta[0, :, 2] == 0)


def test_relation_graph_ignores_padding(tiny_model_cfg):
    torch.manual_seed(0)
    rel = RelationGraph(tiny_model_cfg, in_dim=6)
    p, pos = torch.randn(2, 4, 6), torch.randn(2, 4, 2)
    mask = torch.tensor([[True, True, True, False], [True, True, False, False]])
    r_o, _ = rel(p, pos, mask)
    p2 = p.clone()
    p2[~mask] = 1000.0
    assert torch.allclose(rel(p2, pos, mask)[0], r_o, atol=1e-6)


def test_scene_vae_shapes_and_loss(batch, tiny_model_cfg):
    vae = SceneVAE(tiny_model_cfg)
    c0 = batch["bev"][:, 0]
    mu, logvar = vae.encode(c0)
    assert mu.shape == logvar.shape == (len(c0), tiny_model_cfg.scene_dim)
    assert torch.equal(vae(c0), mu)
    assert vae.decode(mu).shape == (len(c0), 3, tiny_model_cfg.bev_height, tiny_model_cfg.bev_width)
    recon, kl = vae.loss(c0)
    assert recon.shape == kl.shape == () and recon > 0 and kl >= 0


def test_route_encoder_and_action_ranges(batch, tiny_model_cfg):
    r_n = RouteEncoder(tiny_model_cfg)(batch["route"])
    assert r_n.shape == (len(batch["route"]), tiny_model_cfg.route_dim)
    a = ActionHead(5, 8)(torch.randn(16, 5) * 1000)
    assert a.shape == (16, 3)
    assert a[:, 0].abs().max() <= 1 and a[:, 1:].min() >= 0 and a[:, 1:].max() <= 1
    assert squash_action(torch.tensor([[0.0, 0.0, 0.0]])).tolist() == [[0.0, 0.5, 0.5]]
