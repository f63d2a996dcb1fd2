"""Confidence representation learning (paper IV-C): a multi-head GAT over the behaviour features z_i.

Graph weights (the paper's adjacency):  e_ij = (D - d_ij) / D if d_ij <= D else 0, e_ii = 1,
with d_ij the distance between the current positions (x, y of the last history state) of agents
i and j and D = ``confidence_range`` (10 m).

Attention and output, per head w:

    alpha_ij^w = softmax_j( f_k^w(z_i) . f_q^w(z_j) / sqrt(d) ) * e_ij
    k_i        = ||_{w=1..W}  sum_j f_v^w(z_j) * alpha_ij^w

The ``1/sqrt(d)`` (d = per-head width) is the usual scaled dot product; the paper does not write it.
It only sets the softmax temperature. Dense and batched: (B, W, N, N) scores, no loop over samples or
agents. Padded agents (mask False) get zero softmax weight as keys (filled with a large negative
number before the softmax) and zero output rows as queries.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from .config import ModelConfig

NEG = -1e30  # softmax fill for padded keys: exp() underflows to exactly 0, never NaN


def current_positions(hist: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Shapes: hist (B, N, h, 5), mask (B, N) -> (B, N, 2), x and y of the newest history state [m].

    Padded rows are set to 0 so that whatever they hold (even NaN) cannot reach e_ij.
    """
    return hist[:, :, -1, :2].masked_fill(~mask.unsqueeze(-1), 0.0)


def proximity_weights(pos: torch.Tensor, radius: float) -> torch.Tensor:
    """The paper's e_ij: ``(D - d_ij) / D`` for ``d_ij <= D``, else 0; ``e_ii = 1``.

    Shapes: pos (B, N, 2) [m] -> e (B, N, N).
    """
    d = torch.linalg.vector_norm(pos.unsqueeze(2) - pos.unsqueeze(1), dim=-1)
    e = ((radius - d) / radius).clamp(min=0.0)
    eye = torch.eye(pos.shape[1], dtype=torch.bool, device=pos.device)
    return e.masked_fill(eye, 1.0)


def masked_softmax(scores: torch.Tensor, key_mask: torch.Tensor) -> torch.Tensor:
    """Softmax over the last axis, padded keys excluded.

    Shapes: scores (B, W, Q, N), key_mask (B, N) -> (B, W, Q, N), rows sum to 1 over real keys.
    """
    return scores.masked_fill(~key_mask[:, None, None, :], NEG).softmax(dim=-1)


class ConfidenceGraph(nn.Module):
    """Multi-head GAT: z_i -> confidence representation k_i (with f_k, f_q, f_v per head)."""

    def __init__(self, cfg: ModelConfig, in_dim: int | None = None) -> None:
        super().__init__()
        in_dim = cfg.behaviour_dim if in_dim is None else in_dim
        self.heads, self.head_dim = cfg.confidence_heads, cfg.confidence_head_dim
        self.radius = cfg.confidence_range
        width = self.heads * self.head_dim
        self.f_k = nn.Linear(in_dim, width)
        self.f_q = nn.Linear(in_dim, width)
        self.f_v = nn.Linear(in_dim, width)

    @property
    def out_dim(self) -> int:
        return self.heads * self.head_dim

    def _split(self, x: torch.Tensor) -> torch.Tensor:
        """(B, N, W*d) -> (B, W, N, d)."""
        b, n, _ = x.shape
        return x.view(b, n, self.heads, self.head_dim).transpose(1, 2)

    def forward(self, z: torch.Tensor, pos: torch.Tensor, mask: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """Shapes: z (B, N, Dz), pos (B, N, 2) [m], mask (B, N) -> k (B, N, W*d), alpha (B, W, N, N).

        ``k`` is zero on padded rows; ``alpha[b, w, i, j]`` is the paper's alpha_ij^w.
        """
        key, query, value = self._split(self.f_k(z)), self._split(self.f_q(z)), self._split(self.f_v(z))
        scores = key @ query.transpose(-1, -2) / math.sqrt(self.head_dim)  # [i, j] = f_k(z_i).f_q(z_j)
        alpha = masked_softmax(scores, mask) * proximity_weights(pos, self.radius).unsqueeze(1)
        k = (alpha @ value).transpose(1, 2).reshape(z.shape[0], z.shape[1], self.out_dim)
        return k * mask.unsqueeze(-1), alpha
