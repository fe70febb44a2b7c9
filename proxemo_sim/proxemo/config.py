"""Settings of training and augmentation (plain dataclasses, importable without torch)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from proxemo_sim.gait.skeleton import EMOTIONS

MODEL_KINDS = ("full", "fast", "lstm")  # the network kinds (proxemo_sim.proxemo.network.build_model)
# What a model reads ("input" in its config.json): the released min-max image, joints relative to each
# frame's root, or joints relative to the window's mean root (the walker's travel kept).
MINMAX, ROOT_RELATIVE, WINDOW_RELATIVE = "minmax", "root_relative", "window_relative"
INPUTS = {"full": (MINMAX, WINDOW_RELATIVE), "fast": (MINMAX, ROOT_RELATIVE, WINDOW_RELATIVE),
          "lstm": (ROOT_RELATIVE, WINDOW_RELATIVE)}
PRECISIONS = ("auto", "fp32", "bf16")
DEVICES = ("cpu", "cuda", "auto")
DEFAULT_INPUT = {"full": MINMAX, "fast": MINMAX, "lstm": ROOT_RELATIVE}


@dataclass(frozen=True)
class AugmentConfig:
    rate_min: float = 0.75       # window spans rate * window source frames (slower / faster walk)
    rate_max: float = 1.3
    bone_scale: float = 0.12     # bone lengths scaled by U(1 - s, 1 + s) per body part
    tilt_deg: float = 8.0        # camera pitch U(-t, t), roll U(-t/3, t/3)
    offset_std: float = 0.015    # per-joint constant offset, metres
    noise_max: float = 0.015     # white noise std drawn per sample from U(0, noise_max), metres
    # What the robot's camera adds (sensors.camera.CameraConfig); all off by default (the first recipes).
    camera_noise: bool = False   # keypoint and stereo-depth noise of the camera at a distance U(1, 8) m
    dropout_max: float = 0.0     # per joint and frame miss probability drawn per sample from U(0, dropout_max)
    occlusion_prob: float = 0.0  # chance that a body part is hidden for a run of frames (filled as in the loop)
    # Where a skeleton puts its joints (augment.shift_conventions): 0 off (the recipes before session 13); 1 the
    # spread measured between our skeleton and the CMU files' two conventions.
    convention: float = 0.0

    def __post_init__(self) -> None:
        value = self.convention
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 2.0:
            raise ValueError(f"AugmentConfig.convention (--convention-augment) must be a number from 0 to 2, got "
                             f"{value!r}")



def _angles(start: float, step: float) -> list[float]:
    """start, start + step, ... below 360 degrees."""
    return [float(start + step * i) for i in range(int(360 // step) + 1) if start + step * i < 360.0]


@dataclass
class TrainConfig:
    model: str = "fast"
    data: str = ""
    out: str = ""
    n_groups: int = 4
    seed: int = 0
    epochs: int = 20
    batch_size: int = 16
    lr: float = 0.009
    beta1: float = 0.9
    beta2: float = 0.999
    weight_decay: float = 1e-5
    grad_clip: float = 0.0         # max gradient L2 norm; 0: no clipping (the paper's setting)
    lr_decay: float = 0.1          # fraction removed at each decay step
    decay_every: int = 250         # epochs
    samples_per_epoch: int = 0     # 0: the whole augmented training set
    split: tuple[float, float, float] = (0.8, 0.1, 0.1)
    train_angles: list[float] = field(default_factory=lambda: _angles(0.0, 10.0))
    test_angles: list[float] = field(default_factory=lambda: _angles(5.0, 10.0))
    train_distances: list[float] = field(default_factory=lambda: [1.0, 2.0, 3.0, 4.0])
    test_distances: list[float] = field(default_factory=lambda: [1.5, 2.5, 3.5])
    window: int = 75
    max_source_window: int = 100   # longer source windows give room for speed jitter
    augment: bool = True
    augment_config: dict = field(default_factory=lambda: dataclasses.asdict(AugmentConfig()))
    val_samples: int = 512
    checkpoint_every: int = 500    # steps
    time_limit_min: float = 0.0    # 0: none; training stops cleanly (checkpoint kept) when reached
    threads: int = 1
    label_order: tuple[str, ...] = EMOTIONS
    model_kwargs: dict = field(default_factory=dict)
    input: str = ""                # what the model reads: "minmax" or "root_relative"; "": the kind's default
    loop_data: str = ""            # .npz of windows the robot's camera delivered (eval-perception --harvest)
    loop_share: float = 0.5        # share of each batch drawn from loop_data (class-balanced by emotion)
    loop_val_data: str = ""        # held-out loop windows scored after each epoch (val_loop_* in the log)
    device: str = "cpu"            # "cpu", "cuda", or "auto" (cuda where torch sees a GPU)
    init_from: str = ""            # a model folder whose weights start the run (not its optimiser state)
    precision: str = "auto"        # "auto": bf16 autocast where oneDNN runs bf16 natively, else fp32; or "fp32", "bf16"

    def model_input(self) -> str:
        return self.input or DEFAULT_INPUT[self.model]

    def validate(self) -> None:
        if self.model not in MODEL_KINDS:
            raise ValueError(f"--model must be one of {MODEL_KINDS}, got {self.model!r}")
        if self.input and self.input not in INPUTS[self.model]:
            raise ValueError(f"--input: the {self.model} model reads one of {INPUTS[self.model]}, got {self.input!r}")
        if self.n_groups not in (4, 6, 8):
            raise ValueError(f"--n-groups must be 4, 6 or 8, got {self.n_groups}")
        for name in ("epochs", "batch_size", "decay_every", "checkpoint_every", "threads", "window"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if not (self.grad_clip >= 0 and self.grad_clip < float("inf")):
            raise ValueError(f"--grad-clip must be a finite number >= 0, got {self.grad_clip}")
        if not (self.lr > 0 and 0 <= self.lr_decay < 1 and 0 <= self.beta1 < 1 and 0 <= self.beta2 < 1):
            raise ValueError("need lr > 0 and lr_decay, beta1, beta2 in [0, 1)")
        if self.init_from and not (Path(self.init_from) / "config.json").is_file():
            raise ValueError(f"--init-from {self.init_from}: not a model folder (no config.json there)")
        if self.device not in DEVICES:
            raise ValueError(f"--device must be one of {DEVICES}, got {self.device!r}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"--precision must be one of {PRECISIONS}, got {self.precision!r}")
        if not 0.0 <= self.loop_share <= 1.0:
            raise ValueError(f"--loop-share must be in [0, 1], got {self.loop_share}")
        try:
            AugmentConfig(**self.augment_config)  # its own checks, before any data is read
        except TypeError as exc:
            raise ValueError(f"augment_config: {exc}") from None
        split = self.split
        if len(split) != 3 or min(split) < 0 or abs(sum(split) - 1) > 1e-6 or split[2] == 0:
            raise ValueError(f"split must be three fractions (train, val, test) summing to 1, got {split}")
        overlap_a = set(self.train_angles) & set(self.test_angles)
        overlap_d = set(self.train_distances) & set(self.test_distances)
        if overlap_a or overlap_d:
            raise ValueError(f"test views must be absent from training; shared angles {sorted(overlap_a)}, "
                             f"shared distances {sorted(overlap_d)}")
