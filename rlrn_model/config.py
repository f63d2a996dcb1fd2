"""Settings of the model and of its staged training: frozen dataclasses, presets as named instances.

Units are in brackets in each field's comment. :func:`from_dict` rejects unknown keys with the list
of valid ones; ``__post_init__`` checks ranges. Configs are plain data that round-trip through JSON
(:func:`to_dict` / :func:`from_dict`) and are never executed.

The data sizes of :class:`ModelConfig` (``history_len``, ``route_points``, ``bev_height``,
``bev_width``) are not chosen by a preset: :func:`for_dataset` copies them from the dataset's
``SchemaInfo``, and a checkpoint refuses a dataset whose sizes differ.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping

from rlrn_common import settings

from .errors import ConfigError


def _check(cond: bool, what: str, value: Any, allowed: str) -> None:
    if not cond:
        raise ConfigError(f"{what} = {value!r} is out of range (allowed: {allowed})")


MAX_WIDTH = 4096  # [units] of any layer, heads x head size, and [px] of the BEV side
MAX_CONVS = 8  # stride-2 convolutions of one CNN (a 256 px BEV is 1 px after 8)


@dataclass(frozen=True)
class ModelConfig:
    """Widths of every module of Section IV (the paper gives none but D; these are ours)."""

    # data sizes, copied from the dataset (see for_dataset)
    history_len: int = 8  # h [states] per agent b_i
    route_points: int = 8  # [waypoints] in the route N
    bev_height: int = 64  # [px] of every c_i
    bev_width: int = 64  # [px]
    # input scaling (divisors, so the networks see O(1) numbers)
    position_scale: float = 20.0  # [m] x, y of b_i and the route waypoints
    speed_scale: float = 10.0  # [m/s] vx, vy of b_i
    # behaviour learning (IV-B)
    trajectory_dim: int = 32  # dim of v_i = LSTM hidden size of the auto-encoder
    bev_scene_channels: tuple[int, ...] = (16, 32)  # stride-2 convs of the shared stem over c_0
    bev_agent_channels: tuple[int, ...] = (32, 32)  # stride-2 convs over [stem, red mask of c_i]
    bev_dim: int = 32  # dim of m_i
    behaviour_dim: int = 64  # dim of z_i
    # confidence representation learning (IV-C)
    confidence_heads: int = 4  # W, heads of the GAT
    confidence_head_dim: int = 16  # per head; k_i has W * this
    confidence_range: float = 10.0  # D [m] of e_ij (paper: 10 m; the quick preset: 40 m, see PRESETS)
    classifier_hidden: int = 32  # hidden width of the ghost classifier on p_i (stage 3)
    # robust navigation policy (IV-D)
    relation_heads: int = 4  # heads of the star-graph GAT
    relation_head_dim: int = 16  # per head; r_o has heads * this
    relation_range: float = 10.0  # D [m] of e_0j (paper: the same D)
    scene_channels: tuple[int, ...] = (8, 16, 32, 32)  # stride-2 convs of the VAE encoder over c_0
    scene_dim: int = 32  # dim of r_m = VAE latent size
    route_hidden: int = 64  # hidden width of the route MLP
    route_dim: int = 32  # dim of r_n
    policy_hidden: int = 128  # hidden width of the action MLP (and of CIL-Net's branches)
    n_commands: int = 3  # CIL-Net branches: keep lane, change left, change right

    def __post_init__(self) -> None:
        # bounds, so that a config someone hands over (a checkpoint's, --set) cannot ask for 275 GB: every
        # width at most MAX_WIDTH, at most MAX_CONVS convolutions a CNN; the paper's sizes are far below
        for name in ("history_len", "route_points", "trajectory_dim", "bev_dim", "behaviour_dim",
                     "confidence_heads", "confidence_head_dim", "classifier_hidden", "relation_heads",
                     "relation_head_dim", "scene_dim", "route_hidden", "route_dim", "policy_hidden",
                     "n_commands", "bev_height", "bev_width"):
            v = getattr(self, name)
            _check(isinstance(v, int) and 1 <= v <= MAX_WIDTH, f"model.{name}", v, f"an integer in 1..{MAX_WIDTH}")
        for heads, dim in (("confidence_heads", "confidence_head_dim"), ("relation_heads", "relation_head_dim")):
            v = getattr(self, heads) * getattr(self, dim)
            _check(v <= MAX_WIDTH, f"model.{heads} x model.{dim}", v, f"at most {MAX_WIDTH}")
        for name in ("position_scale", "speed_scale", "confidence_range", "relation_range"):
            v = getattr(self, name)
            _check(v > 0, f"model.{name}", v, "> 0")
        for name in ("bev_scene_channels", "bev_agent_channels", "scene_channels"):
            v = getattr(self, name)
            _check(1 <= len(v) <= MAX_CONVS and all(isinstance(c, int) and 1 <= c <= MAX_WIDTH for c in v),
                   f"model.{name}", v, f"a list of 1..{MAX_CONVS} integers in 1..{MAX_WIDTH}")
        stride = 2 ** (len(self.bev_scene_channels) + len(self.bev_agent_channels))
        for name in ("bev_height", "bev_width"):
            v = getattr(self, name)
            _check(v % stride == 0, f"model.{name}", v, f"a multiple of {stride} (the BEV CNN's stride)")
            _check(v % 2 ** len(self.scene_channels) == 0, f"model.{name}", v,
                   f"a multiple of {2 ** len(self.scene_channels)} (the scene VAE's stride)")


@dataclass(frozen=True)
class StageConfig:
    """One training stage: how long and how fast."""

    epochs: int = 1  # [epochs] over the stage's training data
    lr: float = 1e-3  # Adam learning rate

    def __post_init__(self) -> None:
        _check(isinstance(self.epochs, int) and self.epochs >= 0, "stage.epochs", self.epochs, ">= 0")
        _check(0 < self.lr < 1, "stage.lr", self.lr, "0 < lr < 1")


ROW_WEIGHTS = ("equal", "time")  # train.row_weight


@dataclass(frozen=True)
class TrainConfig:
    """The four stages of IV-E and what they share."""

    seed: int = 0  # every random choice of a run derives from it
    batch_size: int = 256  # [samples] (paper: 256)
    val_fraction: float = 0.1  # [-] share of the train split's scenes held out for validation
    trajectory_ae: StageConfig = field(default_factory=lambda: StageConfig(epochs=5))  # stage 1
    scene_vae: StageConfig = field(default_factory=lambda: StageConfig(epochs=5))  # stage 2
    vae_kl_weight: float = 1e-3  # [-] weight of the KL term against the per-pixel reconstruction
    confidence: StageConfig = field(default_factory=lambda: StageConfig(epochs=5))  # stage 3
    imitation: StageConfig = field(default_factory=lambda: StageConfig(epochs=50))  # stage 4
    # [-] stage 4: the brake's squared error counts this many times where the prediction brakes less than the
    # expert (1: the paper's L; see rlrn_model.runs.imitation_loss). The validation loss that picks the best
    # epoch is the same weighted loss; the tables' mAcc and action errors are not weighted
    missed_brake_weight: float = 1.0
    # [-] stage 4: stage 3's ghost cross-entropy on p_i, kept beside the imitation loss at this weight (0: the
    # paper, imitation alone). Imitation alone is free to wipe the ghost axis out of p_i; this keeps it there for
    # the relation graph to read (see rlrn_model.train.ghost_cross_entropy). Ignored by models without a
    # confidence module and by rlrn-f (its confidence path is frozen); the best epoch is still the one of the
    # lowest imitation loss
    ghost_loss_weight: float = 0.0
    # stage 4: how each row counts in the imitation loss (and the validation loss that picks the best epoch).
    # "equal": every row the same (the paper). "time": by the driving time it stands for within its own dataset
    # (rlrn_data.intervals.time_weights): critical-state sampling takes the expert's hard brakes 5x (the expert's
    # data of default) to 25x (a DAgger round of the defaults) as densely as the rest, which "equal" trains on as
    # if they were that common. Stage 4's ghost loss, stages 1-3 and the tables' figures are not weighted
    row_weight: str = "equal"
    keep_checkpoints: int = 2  # [files] the newest checkpoints kept (older ones are pruned)
    progress: bool = True  # show tqdm bars (epoch, loss, samples/s)

    def __post_init__(self) -> None:
        _check(isinstance(self.seed, int) and 0 <= self.seed < 2**31, "train.seed", self.seed, "0..2^31-1")
        _check(isinstance(self.batch_size, int) and self.batch_size >= 1, "train.batch_size",
               self.batch_size, ">= 1")
        _check(0 < self.val_fraction < 1, "train.val_fraction", self.val_fraction, "0 < f < 1")
        _check(self.imitation.epochs >= 1, "train.imitation.epochs", self.imitation.epochs, ">= 1")
        _check(self.vae_kl_weight >= 0, "train.vae_kl_weight", self.vae_kl_weight, ">= 0")
        _check(isinstance(self.missed_brake_weight, (int, float)) and not isinstance(self.missed_brake_weight, bool)
               and 1.0 <= self.missed_brake_weight <= 100.0,
               "train.missed_brake_weight", self.missed_brake_weight, "1..100")
        _check(isinstance(self.ghost_loss_weight, (int, float)) and not isinstance(self.ghost_loss_weight, bool)
               and 0.0 <= self.ghost_loss_weight <= 100.0,
               "train.ghost_loss_weight", self.ghost_loss_weight, "0..100")
        _check(self.row_weight in ROW_WEIGHTS, "train.row_weight", self.row_weight, " or ".join(map(repr, ROW_WEIGHTS)))
        _check(self.keep_checkpoints >= 1, "train.keep_checkpoints", self.keep_checkpoints, ">= 1")


@dataclass(frozen=True)
class Preset:
    """A model and a training config under one name."""

    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


QUICK_RANGE = 40.0  # [m] D of both graphs in the quick preset (see below)

_TINY_MODEL = ModelConfig(trajectory_dim=8, bev_scene_channels=(4, 8), bev_agent_channels=(8, 8), bev_dim=8,
                          behaviour_dim=16, confidence_heads=2, confidence_head_dim=4, classifier_hidden=8,
                          relation_heads=2, relation_head_dim=4, scene_channels=(4, 8), scene_dim=8,
                          route_hidden=16, route_dim=8, policy_hidden=16)

PRESETS: dict[str, Preset] = {
    # tests: seconds on the tiny dataset
    "tiny": Preset(model=_TINY_MODEL,
                   train=TrainConfig(batch_size=16, val_fraction=0.25, trajectory_ae=StageConfig(epochs=1),
                                     scene_vae=StageConfig(epochs=1), confidence=StageConfig(epochs=1),
                                     imitation=StageConfig(epochs=2), progress=False)),
    # the demo: a few minutes per model on 2 CPU cores with the default dataset. D = 40 m, chosen from the data
    # (`rlrn-data info data/default`): the IDM expert follows at s0 + v T (27 m at 25 m/s), so its hazards lie at
    # 28.6 m (median centre distance) and 34.5 m (95th percentile), the `ahead` ghosts at 37.6 m (95th
    # percentile); the paper's 10 m would see 1 % of the hazards and 18 % of the `ahead` ghosts on this highway.
    # Imitation 30 epochs: stage 4 sits on a plateau (the mean action, val loss 0.0089) for its first 8-9
    # epochs on the baseline's 7,228 clean samples before it learns to use the vehicle ahead (0.0026 by epoch
    # 28); the 8 epochs of before stopped on the plateau, and the baseline then predicted no hard brake at all
    # (recall 0 of 199 on clean eval; 0.62 after 30 epochs). Confidence 12 epochs: after 3 the stage-3 loss was
    # still falling fast (0.548, 0.482, 0.441) and its held-out ghost AUROC was 0.814, 0.620 among the agents close
    # ahead; after 12 (loss 0.219) 0.956 and 0.915 (rlrn-t on `default`, content version 8)
    "quick": Preset(model=ModelConfig(confidence_range=QUICK_RANGE, relation_range=QUICK_RANGE),
                    train=TrainConfig(trajectory_ae=StageConfig(epochs=5, lr=3e-3),
                                      scene_vae=StageConfig(epochs=3, lr=3e-3),
                                      confidence=StageConfig(epochs=12), imitation=StageConfig(epochs=30))),
    # Section V: Adam, lr 1e-3, batch 256, up to 50 epochs
    "paper": Preset(model=ModelConfig(),
                    train=TrainConfig(trajectory_ae=StageConfig(epochs=20), scene_vae=StageConfig(epochs=20),
                                      confidence=StageConfig(epochs=20), imitation=StageConfig(epochs=50))),
}


def get_preset(name: str) -> Preset:
    """The named preset; an unknown name lists the known ones."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})")
    return PRESETS[name]


DATA_SIZES = ("history_len", "route_points", "bev_height", "bev_width")  # fields shared with SchemaInfo


def data_sizes(info: Any) -> dict[str, int]:
    """The sizes of a dataset's ``SchemaInfo`` as a plain dict."""
    return {k: int(getattr(info, k)) for k in DATA_SIZES}


def for_dataset(cfg: ModelConfig, info: Any) -> ModelConfig:
    """A copy whose data sizes are those of a dataset's ``SchemaInfo``."""
    return dataclasses.replace(cfg, history_len=int(info.history_len), route_points=int(info.route_points),
                               bev_height=int(info.bev_height), bev_width=int(info.bev_width))


# -- (de)serialisation: the project's one config toolkit (rlrn_common.settings) --------------------------


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain JSON-able dict (tuples become lists)."""
    return settings.to_dict(cfg)


def from_dict(cls: type, data: Any, where: str = "config") -> Any:
    """Build ``cls`` from a JSON object, rejecting unknown keys and values of the wrong kind."""
    with settings.catching(ConfigError):
        return settings.from_dict(cls, data, where)


def with_overrides(preset: Preset, overrides: Mapping[str, Any]) -> Preset:
    """A copy with dotted keys replaced, e.g. ``{"train.imitation.epochs": 3, "model.bev_dim": 16}``."""
    with settings.catching(ConfigError):
        return settings.with_overrides(preset, overrides, "preset")


def parse_override(text: str) -> tuple[str, Any]:
    """``key=value`` with a JSON value (``3``, ``1e-3``, ``[8, 16]``, ``true``); bare words are strings."""
    with settings.catching(ConfigError):
        return settings.parse_override(text)


settings_hash = settings.settings_hash  # names caches by content
