"""``cnn-v1``: the CNN human-behaviour predictor of 000 Sec. III-B (Fig. 7).

Convolution and ReLU, a pooling layer, fully connected layers and a softmax
over the 8 hand-moving directions of 000 Fig. 5b, the layer kinds of 000
Fig. 7; the pooling is an average weighted by position (``DirectionCNN``). The
predicted stand-by is the task position moved the stand-by distance along
the centre of the most probable sector. Runs on the CPU in one thread.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from planner.domain import CellState, Product
from planner.predictor.base import N_SECTORS, STANDBY_DISTANCE, Prediction, offset, sector_angle
from planner.predictor.image import render_state

SHIPPED = Path(str(importlib.resources.files("planner.predictor") / "cnn_v1.pt"))  # package data
# What the scenario images look like (planner/predictor/image.py); weights only fit the layout they saw.
IMAGE_LAYOUT = "hand-centred, shaded robot"


class DirectionCNN(nn.Module):
    """Scenario image (3 x S x S, BGR values in [0, 1]) -> 8 direction logits.

    1. The image is inverted so the white background is 0; the human's task
       is the middle pixel (``image.hand_window``).
    2. Convolution + ReLU layers tell the dot kinds apart (unfinished,
       finished, robot and its shade, the hand) pixel by pixel.
    3. Moment pooling: each feature map is pooled into its mass and its
       first and second moments about the hand (sums of F, F*x, F*y,
       F*(x^2 + y^2)) -- an average pooling weighted by position -- and the
       moments over the mass (the centroid). The direction to the unfinished
       tasks' centroid, where the robot stands and how far (its second
       moment), and how high (its shade's mass) are functions of exactly
       these numbers.
    4. Fully connected layers and the softmax over 8 sectors (000 Fig. 7).

    The strong spatial prior is what lets a few thousand parameters learn the
    human from tens of thousands of scenes without memorising them.
    """

    def __init__(self, size: int = 64, width: int = 8) -> None:
        super().__init__()
        w = width
        lin = (torch.arange(size, dtype=torch.float32) * 2 + 1) / size - 1  # pixel centres in [-1, 1]
        gx = lin[None, :].expand(size, size).clone()
        gy = lin[:, None].expand(size, size).clone()
        # Moment weights about the hand, the image centre (+y up in the world is -row).
        self.register_buffer("moments", torch.stack([torch.ones_like(gx), gx, -gy, gx * gx + gy * gy]),
                             persistent=False)
        self.scale = 64.0 / (size * size)
        self.features = nn.Sequential(
            nn.Conv2d(3, w, 3, padding=1), nn.ReLU(),
            nn.Conv2d(w, w, 1), nn.ReLU(),
        )
        self.head = nn.Sequential(
            nn.Linear(7 * w, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, N_SECTORS),
        )

    def pool(self, f: torch.Tensor) -> torch.Tensor:
        """(N, C, S, S) -> (N, 7C): mass, moments and centroid moments of each feature map about the centre."""
        m = torch.einsum("ncij,mij->ncm", f, self.moments) * self.scale
        centroid = m[:, :, 1:] / (m[:, :, :1] + 0.05)
        return torch.cat([m, centroid], dim=2).flatten(1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.pool(self.features(1.0 - x)))  # inverted: the white background is 0

    def init_weights(self, generator: torch.Generator) -> None:
        """Seeded initialisation from a local generator (no global seeding)."""
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Linear)):
                nn.init.kaiming_uniform_(m.weight, nonlinearity="relu", generator=generator)
                nn.init.zeros_(m.bias)


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """uint8 (N, S, S, 3) -> float (N, 3, S, S) in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)


def save_checkpoint(path: Path, model: DirectionCNN, meta: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().clone() for k, v in model.state_dict().items()}
    torch.save({"state_dict": state, "meta": meta}, path)


def load_checkpoint(path: Path) -> tuple[DirectionCNN, dict[str, Any]]:
    """Weights and metadata; ``OSError`` (one line) when they were trained on another image layout."""
    ck = torch.load(path, map_location="cpu", weights_only=True)
    meta = ck["meta"]
    if meta.get("image") != IMAGE_LAYOUT:
        raise OSError(f"weights file {path}: trained on scenario images {meta.get('image', 'v1')!r}, this version "
                      f"draws {IMAGE_LAYOUT!r} (retrain them with `twin train-predictor`)")
    model = DirectionCNN(size=int(meta["size"]), width=int(meta["width"]))
    model.load_state_dict(ck["state_dict"])
    model.eval()
    return model, meta


class CNNPredictor:
    """Predicts the stand-by sector from the scenario image (000 Sec. III-B)."""

    id = "cnn-v1"

    def __init__(self, model: DirectionCNN, meta: dict[str, Any], standby_distance: float | None = None) -> None:
        self.model = model
        self.meta = meta
        self.standby_distance = float(standby_distance if standby_distance is not None
                                      else meta.get("standby_distance", STANDBY_DISTANCE))

    @classmethod
    def load(cls, weights: str | Path | None = None, standby_distance: float | None = None) -> CNNPredictor:
        path = Path(weights) if weights else SHIPPED
        if not path.is_file():
            raise OSError(f"weights file {path} not found (train them with `twin train-predictor`)")
        torch.set_num_threads(1)
        model, meta = load_checkpoint(path)
        return cls(model, meta, standby_distance)

    def probabilities(self, images: np.ndarray) -> np.ndarray:
        """Softmax scores (N, 8) for uint8 images (N, S, S, 3)."""
        with torch.inference_mode():
            return torch.softmax(self.model(to_tensor(images)), dim=1).numpy()

    def predict(self, state: CellState, task_id: str, product: Product) -> Prediction:
        img = render_state(state, task_id, product, float(self.meta["half_width"]), int(self.meta["size"]))
        probs = self.probabilities(img[None])[0]
        k = int(np.argmax(probs))
        pos = offset(product.task(task_id).position, sector_angle(k), self.standby_distance)
        return Prediction(pos, k, tuple(float(p) for p in probs))
