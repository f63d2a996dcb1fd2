"""rlrn_model/models.py: the registry, every model's shapes and one training step, masking end to end."""

from __future__ import annotations

import pytest
import torch

from rlrn_model.errors import ConfigError
from rlrn_model.models import MODELS, CILNet, RLRN, get_model, get_spec
from rlrn_model.train import imitation_loss

ALL = list(MODELS)


def test_registry_names_and_training_data():
    assert ALL == ["baseline", "rlrn-s", "rlrn-t", "cil-net", "rlrn-wo-c", "rlrn-wo-r", "rlrn-f", "ego-history"]
    assert (get_spec("baseline").n_normal, get_spec("baseline").n_ghost) == ((3,), (0,))
    assert (get_spec("ego-history").n_normal, get_spec("ego-history").n_ghost) == ((3,), (0,))
    assert get_spec("rlrn-s").n_ghost == (1,)
    for name in ("rlrn-t", "cil-net", "rlrn-wo-c", "rlrn-wo-r", "rlrn-f"):
        assert (get_spec(name).n_normal, get_spec(name).n_ghost) == ((3,), (0, 1, 2))


def test_unknown_model_lists_the_known_ones(tiny_model_cfg):
    with pytest.raises(ConfigError, match=r"unknown model 'rlrn-x' \(known: baseline, rlrn-s, rlrn-t, cil-net"):
        get_model("rlrn-x", tiny_model_cfg)


def test_ablation_switches(tiny_model_cfg):
    assert get_model("rlrn-wo-c", tiny_model_cfg).confidence is None
    assert not get_model("rlrn-wo-r", tiny_model_cfg).use_residual
    f = get_model("rlrn-f", tiny_model_cfg)
    assert f.confidence in f.frozen_in_imitation() and f.behaviour.bev in f.frozen_in_imitation()
    t = get_model("rlrn-t", tiny_model_cfg)
    assert t.confidence not in t.frozen_in_imitation()
    assert isinstance(get_model("cil-net", tiny_model_cfg), CILNet)


@pytest.mark.parametrize("name", ALL)
def test_every_model_has_the_right_shapes_and_trains_one_step(name, batch, tiny_model_cfg):
    torch.manual_seed(0)
    model = get_model(name, tiny_model_cfg)
    for part in model.frozen_in_imitation():
        part.requires_grad_(False)
    out = model(batch)
    b, n = batch["agent_mask"].shape
    assert out["action"].shape == (b, 3)
    assert out["action"][:, 0].abs().max() <= 1 and 0 <= out["action"][:, 1:].min() and out["action"][:, 1:].max() <= 1
    if isinstance(model, RLRN) and model.has_confidence:
        assert out["ghost_logit"].shape == (b, n)
        assert torch.all(out["ghost_logit"][~batch["agent_mask"]] == 0)
    params = [p for p in model.parameters() if p.requires_grad]
    before = [p.detach().clone() for p in params]
    opt = torch.optim.Adam(params, lr=1e-3)
    loss = imitation_loss(out["action"], batch["action"])
    opt.zero_grad()
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)
    assert any(not torch.equal(a, p) for a, p in zip(before, params))
    frozen = [p for part in model.frozen_in_imitation() for p in part.parameters()]
    assert frozen and all(p.grad is None for p in frozen)


@pytest.mark.parametrize("name", ["rlrn-t", "rlrn-wo-c", "cil-net"])
def test_padding_agents_changes_nothing(name, batch, tiny_model_cfg, pad):
    torch.manual_seed(0)
    model = get_model(name, tiny_model_cfg).eval()
    with torch.no_grad():
        a = model(batch)
        b = model(pad(batch, 10))
    assert torch.allclose(a["action"], b["action"], atol=1e-5)
    if "ghost_logit" in a:
        assert torch.allclose(a["ghost_logit"], b["ghost_logit"][:, :6], atol=1e-5)


def test_cil_net_branch_follows_the_command(batch, tiny_model_cfg):
    torch.manual_seed(0)
    model = get_model("cil-net", tiny_model_cfg).eval()
    with torch.no_grad():
        outs = [model({**batch, "route_command": torch.full_like(batch["route_command"], c)})["action"]
                for c in range(3)]
    assert not torch.allclose(outs[0], outs[1]) and not torch.allclose(outs[1], outs[2])
    mixed = model(batch)["action"].detach()
    for i, c in enumerate(batch["route_command"].tolist()):
        assert torch.allclose(mixed[i], outs[c][i])


def test_ego_history_reads_only_the_ego_and_the_route(tiny_model_cfg):
    """The null model's action does not move when the neighbours or any BEV change."""
    torch.manual_seed(0)
    model = get_model("ego-history", tiny_model_cfg).eval()
    b, n, c = 4, 3, tiny_model_cfg
    batch = {"agent_hist": torch.randn(b, n, c.history_len, 5), "agent_mask": torch.ones(b, n, dtype=torch.bool),
             "bev": torch.randint(0, 255, (b, n, c.bev_height, c.bev_width, 3), dtype=torch.uint8),
             "route": torch.randn(b, c.route_points, 2), "route_command": torch.zeros(b, dtype=torch.int64)}
    before = model(batch)["action"]
    other = dict(batch, bev=torch.zeros_like(batch["bev"]), agent_hist=batch["agent_hist"].clone())
    other["agent_hist"][:, 1:] += 5.0
    torch.testing.assert_close(model(other)["action"], before)
    moved = dict(batch, route=batch["route"] + 1.0)
    assert not torch.allclose(model(moved)["action"], before)
