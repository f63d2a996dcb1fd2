"""rlrn_model/behaviour.py: shapes, masking, the red mask and the shared-stem BEV CNN."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from rlrn_model.behaviour import BehaviourFeatures, BevEncoder, TrajectoryAutoEncoder, pooled_red_mask, red_mask


def test_batch_follows_the_reader_contract(batch, check_contract):
    check_contract(batch)
    assert not batch["agent_mask"].all()  # the fixture mixes N = 4..6, so some rows are padding


def test_trajectory_autoencoder_shapes(batch, tiny_model_cfg):
    ae = TrajectoryAutoEncoder(tiny_model_cfg)
    v = ae(batch["agent_hist"], batch["agent_mask"])
    b, n = batch["agent_mask"].shape
    assert v.shape == (b, n, tiny_model_cfg.trajectory_dim)
    assert torch.all(v[~batch["agent_mask"]] == 0)
    rows = batch["agent_hist"][batch["agent_mask"]]
    assert ae.decode_rows(ae.encode_rows(rows), rows.shape[1]).shape == rows.shape
    loss = ae.reconstruction_loss(batch["agent_hist"], batch["agent_mask"])
    assert loss.shape == () and torch.isfinite(loss)


def test_red_mask_is_one_on_pure_red_only():
    px = torch.tensor([[[[255, 0, 0], [255, 255, 255], [80, 80, 80], [255, 220, 0], [255, 0, 255], [0, 0, 0]]]],
                      dtype=torch.uint8)
    assert red_mask(px).flatten().tolist() == [255, 0, 0, 35, 0, 0]
    assert red_mask(px).dtype == torch.uint8


def test_pooled_red_mask_by_hand():
    bev = torch.zeros(1, 2, 4, 4, 3, dtype=torch.uint8)
    bev[0, 1, 0, 0] = torch.tensor([255, 0, 0], dtype=torch.uint8)  # one red pixel in the top-left cell of c_1
    bev[0, 0, 3, 3] = torch.tensor([255, 255, 0], dtype=torch.uint8)  # the yellow ego is not red
    pooled = pooled_red_mask(bev, 2)
    assert pooled.shape == (1, 2, 2, 2, 2)
    assert pooled[0, 1, 0].tolist() == [[1.0, 0.0], [0.0, 0.0]]  # max
    assert pooled[0, 1, 1].tolist() == [[0.25, 0.0], [0.0, 0.0]]  # mean
    assert pooled[0, 0].abs().sum() == 0


def test_bev_encoder_shapes_channels_last_and_xavier(batch, tiny_model_cfg):
    enc = BevEncoder(tiny_model_cfg)
    m = enc(batch["bev"], batch["agent_mask"])
    assert m.shape == (*batch["agent_mask"].shape, tiny_model_cfg.bev_dim)
    assert torch.all(m[~batch["agent_mask"]] == 0)
    conv = enc.stem[0]
    assert conv.weight.is_contiguous(memory_format=torch.channels_last)
    assert torch.all(conv.bias == 0)
    bound = (6.0 / (conv.in_channels * 9 + conv.out_channels * 9)) ** 0.5  # Xavier-uniform limit
    assert conv.weight.abs().max() <= bound


def test_bev_encoder_rejects_other_sizes(batch, tiny_model_cfg):
    enc = BevEncoder(tiny_model_cfg)
    with pytest.raises(ValueError, match="built for"):
        enc(batch["bev"][:, :, :16, :16], batch["agent_mask"])


def test_split_first_conv_equals_a_conv_over_the_concatenation(tiny_model_cfg):
    """conv_scene(stem) + conv_red(mask) is one conv over [stem, mask], as the docstring says."""
    enc = BevEncoder(tiny_model_cfg)
    stem = torch.randn(2, enc.agent_scene.in_channels, 16, 16)
    red = torch.randn(2, 2, 16, 16)
    joint = nn.Conv2d(stem.shape[1] + 2, enc.agent_scene.out_channels, 3, stride=2, padding=1)
    with torch.no_grad():
        joint.weight.copy_(torch.cat([enc.agent_scene.weight, enc.agent_red.weight], 1))
        joint.bias.copy_(enc.agent_scene.bias)
    split = enc.agent_scene(stem) + enc.agent_red(red)
    assert torch.allclose(joint(torch.cat([stem, red], 1)), split, atol=1e-5)


def test_red_line_of_agent_i_changes_only_m_i(batch, tiny_model_cfg):
    torch.manual_seed(0)
    enc = BevEncoder(tiny_model_cfg)
    bev = batch["bev"].clone()
    bev[:, 1, 5, 5] = torch.tensor([255, 0, 0], dtype=torch.uint8)  # one more red pixel in c_1 only
    m0, m1 = enc(batch["bev"], batch["agent_mask"]), enc(bev, batch["agent_mask"])
    assert torch.allclose(m0[:, 2:], m1[:, 2:]) and torch.allclose(m0[:, 0], m1[:, 0])
    assert not torch.allclose(m0[:, 1], m1[:, 1])


def test_behaviour_features_ignore_padding(batch, tiny_model_cfg, pad):
    torch.manual_seed(0)
    bfl = BehaviourFeatures(tiny_model_cfg).eval()
    v, z = bfl(batch["agent_hist"], batch["bev"], batch["agent_mask"])
    assert v.shape[-1] == tiny_model_cfg.trajectory_dim and z.shape[-1] == tiny_model_cfg.behaviour_dim
    padded = pad(batch, 9)
    v2, z2 = bfl(padded["agent_hist"], padded["bev"], padded["agent_mask"])
    assert torch.allclose(v, v2[:, :6], atol=1e-6) and torch.allclose(z, z2[:, :6], atol=1e-6)
    assert torch.all(z2[:, 6:] == 0) and torch.all(v2[:, 6:] == 0)


def test_reconstruction_loss_learns(batch, tiny_model_cfg):
    torch.manual_seed(0)
    ae = TrajectoryAutoEncoder(tiny_model_cfg)
    opt = torch.optim.Adam(ae.parameters(), lr=1e-2)
    first = ae.reconstruction_loss(batch["agent_hist"], batch["agent_mask"]).item()
    for _ in range(10):
        loss = ae.reconstruction_loss(batch["agent_hist"], batch["agent_mask"])
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert loss.item() < first
