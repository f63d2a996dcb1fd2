"""Robust navigation policy learning (paper IV-D): r_o, r_m, r_n and the action MLP.

* relation learning: ``p_i = [k_i, v_i]`` (built in :mod:`rlrn_model.models`) aggregated on the
  star graph to the ego by a second multi-head GAT (:class:`RelationGraph`):

      r_o = ||_w  sum_j f_rv^w(p_j) * softmax_j( f_rk^w(p_j) . f_rq^w(p_0) / sqrt(d) ) * e_0j

  with the same e_0j as the confidence graph (radius ``relation_range``) and the same
  ``1/sqrt(d)`` temperature; padded agents are masked before the softmax.
* ``scene_vae``: a VAE over c_0; its mean is r_m. Pre-trained in stage 2 (reconstruction + KL),
  then frozen.
* ``route_encoder``: an MLP over the route waypoints -> r_n.
* :class:`ActionHead`: an MLP over r = [v_0, r_m, r_o, r_n] -> (steer, throttle, brake), squashed
  into their ranges (tanh -> [-1, 1], sigmoid -> [0, 1]).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from .behaviour import conv_stack, images_to_float, mlp, xavier_init_convs
from .confidence import masked_softmax, proximity_weights
from .config import ModelConfig


def squash_action(raw: torch.Tensor) -> torch.Tensor:
    """Shapes: raw (B, 3) -> (B, 3): steer = tanh (in [-1, 1]), throttle and brake = sigmoid (in [0, 1])."""
    return torch.cat([torch.tanh(raw[:, :1]), torch.sigmoid(raw[:, 1:])], dim=1)


class RelationGraph(nn.Module):
    """Multi-head GAT on the star graph to the ego: p_i -> r_o (f_rk, f_rq, f_rv, e_0j)."""

    def __init__(self, cfg: ModelConfig, in_dim: int) -> None:
        super().__init__()
        self.heads, self.head_dim = cfg.relation_heads, cfg.relation_head_dim
        self.radius = cfg.relation_range
        width = self.heads * self.head_dim
        self.f_rk = nn.Linear(in_dim, width)
        self.f_rq = nn.Linear(in_dim, width)
        self.f_rv = nn.Linear(in_dim, width)

    @property
    def out_dim(self) -> int:
        return self.heads * self.head_dim

    def forward(self, p: torch.Tensor, pos: torch.Tensor, mask: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Shapes: p (B, N, Dp), pos (B, N, 2) [m], mask (B, N) -> r_o (B, W*d), beta (B, W, N).

        ``beta[b, w, j]`` is the weight of agent j in head w: softmax_j(...) * e_0j.
        """
        b, n, _ = p.shape
        key = self.f_rk(p).view(b, n, self.heads, self.head_dim)  # (B, N, W, d)
        value = self.f_rv(p).view(b, n, self.heads, self.head_dim)
        query = self.f_rq(p[:, 0]).view(b, self.heads, self.head_dim)  # the ego's p_0
        scores = torch.einsum("bnwd,bwd->bwn", key, query) / math.sqrt(self.head_dim)
        e0 = proximity_weights(pos, self.radius)[:, 0]  # (B, N), e_0j
        beta = masked_softmax(scores.unsqueeze(2), mask).squeeze(2) * e0.unsqueeze(1)
        r_o = torch.einsum("bwn,bnwd->bwd", beta, value).reshape(b, self.out_dim)
        return r_o, beta


class SceneVAE(nn.Module):
    """VAE over the ego's BEV c_0; r_m is the posterior mean. Stride-2 convs down, transposed convs up."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        chans = list(cfg.scene_channels)
        stride = 2 ** len(chans)
        self.grid = (chans[-1], cfg.bev_height // stride, cfg.bev_width // stride)
        flat = chans[-1] * self.grid[1] * self.grid[2]
        self.encoder = conv_stack([3, *chans])
        self.to_latent = nn.Linear(flat, 2 * cfg.scene_dim)
        self.from_latent = nn.Linear(cfg.scene_dim, flat)
        up: list[nn.Module] = []
        outs = [*reversed(chans[:-1]), 3]
        for i, (a, c) in enumerate(zip(reversed(chans), outs)):
            up.append(nn.ConvTranspose2d(a, c, 4, stride=2, padding=1))
            if i < len(outs) - 1:
                up.append(nn.ReLU())
        self.decoder = nn.Sequential(*up)
        xavier_init_convs(self)
        self.to(memory_format=torch.channels_last)

    def encode(self, c0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Shapes: c0 uint8 (B, H, W, 3) -> mu (B, Dm), logvar (B, Dm)."""
        h = self.encoder(images_to_float(c0)).flatten(1)
        mu, logvar = self.to_latent(h).chunk(2, dim=1)
        return mu, logvar

    def decode(self, latent: torch.Tensor) -> torch.Tensor:
        """Shapes: latent (B, Dm) -> image logits (B, 3, H, W) (sigmoid gives RGB in [0, 1])."""
        h = self.from_latent(latent).view(-1, *self.grid).contiguous(memory_format=torch.channels_last)
        return self.decoder(F.relu(h))

    def forward(self, c0: torch.Tensor) -> torch.Tensor:
        """Shapes: c0 uint8 (B, H, W, 3) -> r_m (B, Dm), the posterior mean."""
        return self.encode(c0)[0]

    PRETRAIN_KEYS = ("bev",)  # what pretrain_loss reads of a batch

    def pretrain_loss(self, batch: dict, train) -> torch.Tensor:
        """Stage 2: reconstruction of c_0 plus ``train.vae_kl_weight`` times the KL term."""
        recon, kl = self.loss(batch["bev"][:, 0])
        return recon + train.vae_kl_weight * kl

    def loss(self, c0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Stage 2: (reconstruction, KL). Reconstruction = per-pixel BCE against c_0 / 255;
        KL = mean over the batch of KL(q(r_m | c_0) || N(0, I)) summed over latent dims.
        The stage minimises ``reconstruction + kl_weight * KL``.

        Shapes: c0 uint8 (B, H, W, 3) -> two scalars.
        """
        mu, logvar = self.encode(c0)
        latent = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
        recon = F.binary_cross_entropy_with_logits(self.decode(latent), images_to_float(c0))
        kl = (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(dim=1)).mean()
        return recon, kl


class RouteEncoder(nn.Module):
    """MLP over the route waypoints -> r_n."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.scale = cfg.position_scale
        self.net = mlp([2 * cfg.route_points, cfg.route_hidden, cfg.route_dim], final_activation=True)

    def forward(self, route: torch.Tensor) -> torch.Tensor:
        """Shapes: route (B, P, 2) [m, ego frame] -> r_n (B, route_dim)."""
        return self.net(route.flatten(1) / self.scale)


class ActionHead(nn.Module):
    """MLP over r = [v_0, r_m, r_o, r_n] -> (steer, throttle, brake) in their ranges."""

    def __init__(self, in_dim: int, hidden: int) -> None:
        super().__init__()
        self.net = mlp([in_dim, hidden, hidden, 3])

    def forward(self, r: torch.Tensor) -> torch.Tensor:
        """Shapes: r (B, Dr) -> action (B, 3): steer [-1, 1], throttle [0, 1], brake [0, 1]."""
        return squash_action(self.net(r))
