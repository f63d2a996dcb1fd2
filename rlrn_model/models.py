"""The named models of Section V-B (plus the ablations), looked up by name, and the data each trains on.

========== ============================================================= =============================
name        architecture                                                  train split partitions
========== ============================================================= =============================
baseline    full RLRN                                                     N_v = 3, N_g = 0 (clean)
rlrn-s      full RLRN                                                     N_v = 3, N_g = 1
rlrn-t      full RLRN                                                     N_v = 3, N_g in {0, 1, 2}
cil-net     conditional imitation from z_0, one branch per route command  N_v = 3, N_g in {0, 1, 2}
rlrn-wo-c   no confidence module: p_i = [z_i, v_i]                        as rlrn-t
rlrn-wo-r   no residual v_i: p_i = k_i                                    as rlrn-t
rlrn-f      confidence path (BEV CNN, z-MLP, GAT) frozen after stage 3    as rlrn-t
ego-history null model: the ego's v_0 and the route r_n only (no BEV,       as baseline
            no neighbours)
========== ============================================================= =============================

Every model takes a batch of the reader (a dict) and returns a dict with ``action`` (B, 3) and,
where it has a confidence module, ``ghost_logit`` (B, N): the stage-3 classifier's logit that agent i
is a ghost (meaningful where stage 3 ran; 0 on padded rows). The training code asks a model
which of its parts stages 1-3 train (:meth:`pretrained_parts`, :meth:`confidence_parts`) and which
stay frozen in stage 4 (:meth:`frozen_in_imitation`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import torch
from torch import nn

from .behaviour import BehaviourFeatures, TrajectoryAutoEncoder, mlp
from .confidence import ConfidenceGraph, current_positions
from .config import ModelConfig
from .errors import ConfigError
from .policy import ActionHead, RelationGraph, RouteEncoder, SceneVAE, squash_action

Batch = Mapping[str, object]


class RLRN(nn.Module):
    """The full network of Fig. 2, with switches for the ablations.

    ``confidence``: the GAT of IV-C is present (else p_i = [z_i, v_i], rlrn-wo-c);
    ``residual``: p_i = [k_i, v_i] (else p_i = k_i, rlrn-wo-r);
    ``freeze_confidence``: the confidence path stays at its stage-3 weights in stage 4 (rlrn-f).
    """

    def __init__(self, cfg: ModelConfig, *, confidence: bool = True, residual: bool = True,
                 freeze_confidence: bool = False) -> None:
        super().__init__()
        if not confidence and not residual:
            raise ConfigError("an RLRN without confidence module needs the residual v_i")
        self.use_residual = residual
        self.freeze_confidence = freeze_confidence
        self.behaviour = BehaviourFeatures(cfg)
        self.confidence = ConfidenceGraph(cfg) if confidence else None
        base = self.confidence.out_dim if confidence else cfg.behaviour_dim
        p_dim = base + (cfg.trajectory_dim if residual else 0)
        self.ghost_classifier = mlp([p_dim, cfg.classifier_hidden, 1]) if confidence else None
        self.relation = RelationGraph(cfg, p_dim)
        self.scene_vae = SceneVAE(cfg)
        self.route_encoder = RouteEncoder(cfg)
        r_dim = cfg.trajectory_dim + cfg.scene_dim + self.relation.out_dim + cfg.route_dim
        self.policy = ActionHead(r_dim, cfg.policy_hidden)

    @property
    def has_confidence(self) -> bool:
        return self.confidence is not None

    def agent_features(self, batch: Batch) -> dict[str, torch.Tensor]:
        """v_i, z_i, k_i and p_i of every agent.

        Shapes: agent_hist (B, N, h, 5), agent_mask (B, N), bev uint8 (B, N, H, W, 3)
        -> v (B, N, Dv), z (B, N, Dz), k (B, N, W*d) (if a confidence module), p (B, N, Dp),
        pos (B, N, 2); all zero on padded rows.
        """
        hist, mask = batch["agent_hist"], batch["agent_mask"]
        v, z = self.behaviour(hist, batch["bev"], mask)
        pos = current_positions(hist, mask)
        out = {"v": v, "z": z, "pos": pos}
        if self.confidence is not None:
            out["k"], out["alpha"] = self.confidence(z, pos, mask)
            base = out["k"]
        else:
            base = z
        out["p"] = torch.cat([base, v], dim=-1) if self.use_residual else base
        return out

    def ghost_logits(self, p: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """The stage-3 classifier on p_i. Shapes: p (B, N, Dp), mask (B, N) -> (B, N), 0 on padding."""
        return self.ghost_classifier(p).squeeze(-1) * mask

    def forward(self, batch: Batch) -> dict[str, torch.Tensor]:
        """Shapes: agent_hist (B, N, h, 5), agent_mask (B, N), bev uint8 (B, N, H, W, 3), route (B, P, 2)
        -> action (B, 3) [steer, throttle, brake], ghost_logit (B, N) (models with a confidence module).
        """
        f = self.agent_features(batch)
        mask = batch["agent_mask"]
        r_o, _ = self.relation(f["p"], f["pos"], mask)
        r_m = self.scene_vae(batch["bev"][:, 0])
        r_n = self.route_encoder(batch["route"])
        out = {"action": self.policy(torch.cat([f["v"][:, 0], r_m, r_o, r_n], dim=1))}
        if self.ghost_classifier is not None:
            out["ghost_logit"] = self.ghost_logits(f["p"], mask)
        return out

    def pretrained_parts(self) -> dict[str, nn.Module]:
        """Stage 1-2 modules by stage name (cached across models, frozen afterwards)."""
        return {"trajectory_ae": self.behaviour.trajectory, "scene_vae": self.scene_vae}

    def confidence_parts(self) -> list[nn.Module]:
        """What stage 3 trains (empty: no stage 3)."""
        if self.confidence is None:
            return []
        return [self.behaviour.bev, self.behaviour.fuse, self.confidence, self.ghost_classifier]

    def frozen_in_imitation(self) -> list[nn.Module]:
        frozen: list[nn.Module] = list(self.pretrained_parts().values())
        if self.freeze_confidence:
            frozen += self.confidence_parts()
        return frozen


class CILNet(nn.Module):
    """Conditional imitation learning (Codevilla et al.) from the ego's behaviour features z_0.

    A shared MLP over z_0 feeds one action head per route command (0 keep lane, 1 change left,
    2 change right); the command of the sample (``route_command``) selects the branch. All
    branches run batched and the selected one is gathered (no per-sample loop). Only the ego's
    history and BEV are read.
    """

    has_confidence = False

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.n_commands = cfg.n_commands
        self.behaviour = BehaviourFeatures(cfg)
        self.trunk = mlp([cfg.behaviour_dim, cfg.policy_hidden, cfg.policy_hidden], final_activation=True)
        self.branches = nn.Linear(cfg.policy_hidden, 3 * cfg.n_commands)

    def forward(self, batch: Batch) -> dict[str, torch.Tensor]:
        """Shapes: agent_hist (B, N, h, 5), agent_mask (B, N), bev uint8 (B, N, H, W, 3),
        route_command int64 (B,) -> action (B, 3).
        """
        hist, bev, mask = batch["agent_hist"], batch["bev"], batch["agent_mask"]
        _, z = self.behaviour(hist[:, :1], bev[:, :1], mask[:, :1])
        raw = self.branches(self.trunk(z[:, 0])).view(-1, self.n_commands, 3)
        command = batch["route_command"].clamp(0, self.n_commands - 1)
        return {"action": squash_action(raw[torch.arange(raw.shape[0], device=raw.device), command])}

    def pretrained_parts(self) -> dict[str, nn.Module]:
        return {"trajectory_ae": self.behaviour.trajectory}

    def confidence_parts(self) -> list[nn.Module]:
        return []

    def frozen_in_imitation(self) -> list[nn.Module]:
        return list(self.pretrained_parts().values())


class EgoHistory(nn.Module):
    """The null model: RLRN's policy input without the map and the neighbours, r = [v_0, r_n].

    v_0 comes from the same pre-trained, frozen LSTM auto-encoder as in RLRN (stage 1, shared through
    the cache), r_n from the route MLP, and the action head is RLRN's. Whatever ``baseline`` scores
    above it is what the BEV and the other vehicles add; if that is nothing, the data does not make
    the neighbours matter.
    """

    has_confidence = False

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.trajectory = TrajectoryAutoEncoder(cfg)
        self.route_encoder = RouteEncoder(cfg)
        self.policy = ActionHead(cfg.trajectory_dim + cfg.route_dim, cfg.policy_hidden)

    def forward(self, batch: Batch) -> dict[str, torch.Tensor]:
        """Shapes: agent_hist (B, N, h, 5), agent_mask (B, N), route (B, P, 2) -> action (B, 3).
        Only agent 0 (the ego) and the route are read."""
        v0 = self.trajectory(batch["agent_hist"][:, :1], batch["agent_mask"][:, :1])[:, 0]
        return {"action": self.policy(torch.cat([v0, self.route_encoder(batch["route"])], dim=1))}

    def pretrained_parts(self) -> dict[str, nn.Module]:
        return {"trajectory_ae": self.trajectory}

    def confidence_parts(self) -> list[nn.Module]:
        return []

    def frozen_in_imitation(self) -> list[nn.Module]:
        return list(self.pretrained_parts().values())


@dataclass(frozen=True)
class ModelSpec:
    """A registered model: how to build it and which train partitions it learns from."""

    name: str
    summary: str
    n_normal: tuple[int, ...]  # N_v of the train partitions
    n_ghost: tuple[int, ...]  # N_g of the train partitions
    build: Callable[[ModelConfig], nn.Module]


_ALL_GHOSTS = (0, 1, 2)

MODELS: dict[str, ModelSpec] = {s.name: s for s in (
    ModelSpec("baseline", "full RLRN trained on clean data only", (3,), (0,), lambda c: RLRN(c)),
    ModelSpec("rlrn-s", "full RLRN trained with one ghost", (3,), (1,), lambda c: RLRN(c)),
    ModelSpec("rlrn-t", "full RLRN trained with 0-2 ghosts", (3,), _ALL_GHOSTS, lambda c: RLRN(c)),
    ModelSpec("cil-net", "conditional imitation from z_0, command branches", (3,), _ALL_GHOSTS,
              lambda c: CILNet(c)),
    ModelSpec("rlrn-wo-c", "RLRN without confidence module (p_i = [z_i, v_i])", (3,), _ALL_GHOSTS,
              lambda c: RLRN(c, confidence=False)),
    ModelSpec("rlrn-wo-r", "RLRN without residual v_i (p_i = k_i)", (3,), _ALL_GHOSTS,
              lambda c: RLRN(c, residual=False)),
    ModelSpec("rlrn-f", "RLRN with the confidence path frozen after pre-training", (3,), _ALL_GHOSTS,
              lambda c: RLRN(c, freeze_confidence=True)),
    ModelSpec("ego-history", "null model: the ego's history and the route only, clean data", (3,), (0,),
              lambda c: EgoHistory(c)),
)}


def get_spec(name: str) -> ModelSpec:
    """The registered spec; an unknown name lists the known ones."""
    if name not in MODELS:
        raise ConfigError(f"unknown model {name!r} (known: {', '.join(MODELS)})")
    return MODELS[name]


def get_model(name: str, cfg: ModelConfig) -> nn.Module:
    """Build the named model (random initialisation; seed torch first for a reproducible one)."""
    return get_spec(name).build(cfg)
