"""Behaviour learning (paper IV-B): b_i -> v_i (LSTM auto-encoder), c_i -> m_i (BEV CNN), [v_i, m_i] -> z_i.

Padded agents (``mask`` False) cannot change any output. The LSTM gathers the real rows
(``mask.nonzero()``), runs on those only and scatters the result back into zeros. The BEV CNN's
light per-agent part runs densely over all N rows (each row independently) and zeroes the padded
ones afterwards: gathering the real rows of the (B, N, H, W, 3) images cost more than the <= 1/3
of padding it saves in the training mix (N_g = 0..2 padded to N = 6).

The BEV CNN and the shared image
--------------------------------
The N images c_i of one sample are the same ego-centred scene and differ only in which agent's
trajectory is drawn red. Running a full CNN over all N images (the obvious design) spends N times
the work on the same road and vehicles. :class:`BevEncoder` instead

1. runs a *shared stem* (``bev_scene_channels``, stride-2 convs) once per sample over c_0, the
   scene as the ego sees it, down to 1/4 resolution (1/2^len(stem));
2. for each agent takes the *red mask* of c_i, ``redness = max(R - max(G, B), 0) / 255``
   (1 on the pure-red line, 0 on grey, white, yellow, blue, green or black pixels), max- and
   average-pooled to the stem's resolution (where the line passes through a cell, and how much of
   it), computed in uint8 on the raw images;
3. runs the per-agent convs (``bev_agent_channels``) at that reduced resolution over the
   concatenation [stem features, the two mask channels], then a global average pool and a linear
   layer -> m_i. The first of these convs is linear in its input, so it is computed as
   ``conv_scene(stem) + conv_red(mask)``: the wide scene part once per sample, only the 2-channel
   part per agent (mathematically the same conv over the concatenation, ~1/17 of its per-agent cost).

The per-agent part thus sees the road around the trajectory (spatially aligned, not only a global
vector) at 1/16 of the pixels. The stem's input c_0 also holds the ego's own red line; it is the
same for every agent of a sample and acts as a marker of the ego.
Convolutions use ``channels_last`` (the uint8 (H, W, 3) images are already in that layout) and
Xavier initialisation (paper V). Its training throughput is ``training.train_n6`` of ``make bench``
(``python -m rlrn_model.bench``: rlrn-t, quick preset, 64 x 64 BEVs, N = 6, loader included).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from .config import ModelConfig

STATE_DIM = 5  # x, y, vx, vy, theta


def mlp(sizes: list[int], final_activation: bool = False) -> nn.Sequential:
    """Linear layers with ReLU between them (and after the last if ``final_activation``)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or final_activation:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def conv_stack(channels: list[int]) -> nn.Sequential:
    """3x3 stride-2 convs with ReLU: each halves H and W."""
    layers: list[nn.Module] = []
    for a, b in zip(channels[:-1], channels[1:]):
        layers += [nn.Conv2d(a, b, 3, stride=2, padding=1), nn.ReLU()]
    return nn.Sequential(*layers)


def xavier_init_convs(module: nn.Module) -> None:
    """Xavier-uniform weights and zero biases for every (transposed) convolution (paper V)."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)


def images_to_float(images: torch.Tensor) -> torch.Tensor:
    """uint8 (M, H, W, 3) RGB -> float (M, 3, H, W) in [0, 1], channels_last in memory."""
    return images.permute(0, 3, 1, 2).float().mul_(1.0 / 255.0)


def red_mask(images: torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W, 3) -> uint8 (..., H, W): ``max(R - max(G, B), 0)``, 255 on pure red, 0 on grey,
    white, yellow, blue, green or black pixels."""
    r = images[..., 0]
    return r - torch.minimum(r, torch.maximum(images[..., 1], images[..., 2]))  # uint8, never below 0


def pooled_red_mask(bev: torch.Tensor, pool: int) -> torch.Tensor:
    """The red mask of every c_i, max- and mean-pooled over ``pool`` x ``pool`` cells, in [0, 1].

    Shapes: bev uint8 (B, N, H, W, 3) -> float (B, N, 2, H/pool, W/pool) [max, mean].
    Reductions over a reshaped view in uint8 / int32: cheaper than converting N full images to float.
    """
    b, n, h, w, _ = bev.shape
    cells = red_mask(bev).view(b, n, h // pool, pool, w // pool, pool)
    peak = cells.amax(dim=5).amax(dim=3).float()  # innermost first: faster than both at once
    mean = cells.sum(dim=5, dtype=torch.int32).sum(dim=3).float().div_(pool * pool)
    return torch.stack([peak, mean], dim=2).div_(255.0)


def scatter_rows(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(M, D) values of the real rows -> (B, N, D) with zeros on padding (M = mask.sum())."""
    out = values.new_zeros(*mask.shape, values.shape[-1])
    out[mask] = values
    return out


class TrajectoryAutoEncoder(nn.Module):
    """LSTM auto-encoder over each agent's history b_i: encoder -> v_i, decoder -> b̂_i.

    States are divided by (position_scale, position_scale, speed_scale, speed_scale, 1) before the
    encoder; the reconstruction is in those normalised units. Pre-trained in stage 1, then frozen.
    """

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        d = cfg.trajectory_dim
        ps, ss = cfg.position_scale, cfg.speed_scale
        self.register_buffer("state_scale", torch.tensor([ps, ps, ss, ss, 1.0]), persistent=False)
        self.encoder = nn.LSTM(STATE_DIM, d, batch_first=True)
        self.decoder = nn.LSTM(d, d, batch_first=True)
        self.readout = nn.Linear(d, STATE_DIM)

    def encode_rows(self, hist: torch.Tensor) -> torch.Tensor:
        """Shapes: hist (M, h, 5) [m, m, m/s, m/s, rad] -> v (M, D)."""
        _, (h_n, _) = self.encoder(hist / self.state_scale)
        return h_n[-1]

    def decode_rows(self, v: torch.Tensor, steps: int) -> torch.Tensor:
        """Shapes: v (M, D) -> b̂ (M, steps, 5), normalised units, oldest first."""
        out, _ = self.decoder(v.unsqueeze(1).expand(-1, steps, -1))
        return self.readout(out)

    def forward(self, hist: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Shapes: hist (B, N, h, 5), mask (B, N) -> v (B, N, D), zeros on padding."""
        return scatter_rows(self.encode_rows(hist[mask]), mask)

    PRETRAIN_KEYS = ("agent_hist", "agent_mask")  # what pretrain_loss reads of a batch

    def pretrain_loss(self, batch: dict, train=None) -> torch.Tensor:
        """Stage 1: the reconstruction loss of every real agent's history (``train`` is not needed)."""
        return self.reconstruction_loss(batch["agent_hist"], batch["agent_mask"])

    def reconstruction_loss(self, hist: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Mean squared error of b̂_i against b_i over the real agents (normalised units).

        Shapes: hist (B, N, h, 5), mask (B, N) -> scalar.
        """
        rows = hist[mask]
        recon = self.decode_rows(self.encode_rows(rows), rows.shape[1])
        return F.mse_loss(recon, rows / self.state_scale)


class BevEncoder(nn.Module):
    """The BEV CNN: c_i -> m_i, encoding the shared scene once per sample (see the module docstring)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.stem = conv_stack([3, *cfg.bev_scene_channels])
        self.pool = 2 ** len(cfg.bev_scene_channels)
        first = cfg.bev_agent_channels[0]
        # the first per-agent conv over [stem, red max, red mean], split into its two linear parts
        self.agent_scene = nn.Conv2d(cfg.bev_scene_channels[-1], first, 3, stride=2, padding=1)
        self.agent_red = nn.Conv2d(2, first, 3, stride=2, padding=1, bias=False)
        self.agent = nn.Sequential(nn.ReLU(), *conv_stack(list(cfg.bev_agent_channels)))
        self.head = nn.Linear(cfg.bev_agent_channels[-1], cfg.bev_dim)
        self.bev_size = (cfg.bev_height, cfg.bev_width)
        xavier_init_convs(self)
        self.to(memory_format=torch.channels_last)

    def forward(self, bev: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        """Shapes: bev uint8 (B, N, H, W, 3), mask (B, N) -> m (B, N, bev_dim), zeros on padding."""
        b, n, h, w, _ = bev.shape
        if (h, w) != self.bev_size:
            raise ValueError(f"BEV of {(h, w)} px but the model was built for {self.bev_size}")
        scene = self.agent_scene(self.stem(images_to_float(bev[:, 0])))  # (B, C1, h', w'), once per sample
        red = pooled_red_mask(bev, self.pool).flatten(0, 1)  # (B*N, 2, H/p, W/p)
        red = self.agent_red(red.contiguous(memory_format=torch.channels_last))  # (B*N, C1, h', w')
        x = (red.unflatten(0, (b, n)) + scene.unsqueeze(1)).flatten(0, 1)
        x = self.agent(x.contiguous(memory_format=torch.channels_last))
        m = self.head(x.mean(dim=(2, 3))).view(b, n, -1)
        return m * mask.unsqueeze(-1)


class BehaviourFeatures(nn.Module):
    """The BFL module: v_i from the (frozen) trajectory encoder, m_i from the BEV CNN, z_i = MLP([v_i, m_i])."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.trajectory = TrajectoryAutoEncoder(cfg)
        self.bev = BevEncoder(cfg)
        self.fuse = mlp([cfg.trajectory_dim + cfg.bev_dim, cfg.behaviour_dim, cfg.behaviour_dim])

    def forward(self, hist: torch.Tensor, bev: torch.Tensor, mask: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Shapes: hist (B, N, h, 5), bev uint8 (B, N, H, W, 3), mask (B, N) -> v (B, N, Dv), z (B, N, Dz).

        Both are zero on padded rows.
        """
        v = self.trajectory(hist, mask)
        m = self.bev(bev, mask)
        z = self.fuse(torch.cat([v, m], dim=-1)) * mask.unsqueeze(-1)
        return v, z
