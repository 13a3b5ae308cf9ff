"""Training loop for ``cnn-v1``: seeded, CPU, 70/15/15 split as in 000 Sec. III-B.

The loss is the cross entropy of 000 Sec. III-B (softmax scores against the
one-hot ground-truth direction). The weights of the epoch with the best
validation accuracy are kept; the test split is scored once, at the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from planner.predictor.base import N_SECTORS
from planner.predictor.cnn import DirectionCNN, to_tensor


@dataclass
class Split:
    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


@dataclass
class TrainResult:
    model: DirectionCNN
    split: Split
    history: list[dict[str, float]] = field(default_factory=list)
    best_epoch: int = 0


def split_indices(n: int, seed: int, fractions: tuple[float, float] = (0.70, 0.15)) -> Split:
    """Seeded 70/15/15 train/validation/test split of ``n`` samples."""
    perm = np.random.default_rng(seed).permutation(n)
    a = int(round(fractions[0] * n))
    b = a + int(round(fractions[1] * n))
    return Split(np.sort(perm[:a]), np.sort(perm[a:b]), np.sort(perm[b:]))


def accuracy(model: DirectionCNN, images: np.ndarray, labels: np.ndarray, batch: int = 512) -> float:
    return float((predict_labels(model, images, batch) == labels).mean()) if len(labels) else float("nan")


def predict_labels(model: DirectionCNN, images: np.ndarray, batch: int = 512) -> np.ndarray:
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(images), batch):
            out.append(model(to_tensor(images[i:i + batch])).argmax(dim=1).numpy())
    return np.concatenate(out) if out else np.zeros(0, dtype=np.int64)


def confusion(truth: np.ndarray, pred: np.ndarray) -> np.ndarray:
    m = np.zeros((N_SECTORS, N_SECTORS), dtype=np.int64)
    np.add.at(m, (truth, pred), 1)
    return m


def train(images: np.ndarray, labels: np.ndarray, *, seed: int = 0, epochs: int = 12, batch_size: int = 32,
          lr: float = 5e-3, width: int = 8, augment: bool = False,
          progress: Callable[[int, dict[str, float]], None] | None = None) -> TrainResult:
    """Train a ``DirectionCNN`` on uint8 images (N, S, S, 3) and sector labels (N,).

    Deterministic for a seed: the initialisation and the mini-batch order come
    from local generators seeded with ``seed`` (no global seeding).
    """
    split = split_indices(len(labels), seed)
    g = torch.Generator().manual_seed(seed)
    model = DirectionCNN(size=images.shape[1], width=width)
    model.init_weights(g)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(1, epochs))
    loss_fn = nn.CrossEntropyLoss()  # 000 Sec. III-B loss
    y_all = torch.from_numpy(labels.astype(np.int64))
    tr = torch.from_numpy(split.train)
    best = (-1.0, 0, None)
    history: list[dict[str, float]] = []
    for epoch in range(1, epochs + 1):
        model.train()
        order = tr[torch.randperm(len(tr), generator=g)]
        total, n = 0.0, 0
        for i in range(0, len(order), batch_size):
            idx = order[i:i + batch_size]
            xb, yb = to_tensor(images[idx.numpy()]), y_all[idx]
            # Optional: mirror images swap directions (the FMU's rules are mirror-symmetric).
            if augment:
                if torch.rand((), generator=g) < 0.5:
                    xb, yb = xb.flip(3), _FLIP_X[yb]
                if torch.rand((), generator=g) < 0.5:
                    xb, yb = xb.flip(2), _FLIP_Y[yb]
            opt.zero_grad()
            loss = loss_fn(model(xb), yb)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            n += len(idx)
        sched.step()
        val_acc = accuracy(model, images[split.val], labels[split.val])
        row = {"epoch": float(epoch), "loss": total / max(n, 1), "val_acc": val_acc}
        history.append(row)
        if val_acc > best[0]:
            best = (val_acc, epoch, {k: v.detach().clone() for k, v in model.state_dict().items()})
        if progress is not None:
            progress(epoch, row)
    model.load_state_dict(best[2])
    model.eval()
    return TrainResult(model, split, history, best[1])


# Sector k -> its mirror image: flipping columns mirrors x (k -> 4 - k), flipping rows mirrors y (k -> -k).
_FLIP_X = torch.tensor([(4 - k) % N_SECTORS for k in range(N_SECTORS)])
_FLIP_Y = torch.tensor([(-k) % N_SECTORS for k in range(N_SECTORS)])
