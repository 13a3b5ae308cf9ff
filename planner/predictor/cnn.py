"""``cnn-v1``: the CNN human-behaviour predictor of 000 Sec. III-B (Fig. 7).

Convolution, ReLU and max-pooling three times, then two fully connected
layers and a softmax over the 8 hand-moving directions of 000 Fig. 5b. The
predicted stand-by is the task position moved the stand-by distance along
the centre of the most probable sector. Runs on the CPU in one thread.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from planner.domain import CellState, Product
from planner.predictor.base import N_SECTORS, STANDBY_DISTANCE, Prediction, offset, sector_angle
from planner.predictor.image import Window, product_window, render_state

SHIPPED = Path(__file__).with_name("cnn_v1.pt")


class DirectionCNN(nn.Module):
    """Scenario image (3 x S x S, BGR values in [0, 1]) -> 8 direction logits.

    1. A fixed layer re-centres the view on the human's (blue) task: it finds
       the blue dot (the soft centroid of the blue-only mask) and resamples
       the inverted image so that dot sits in the middle, same scale, empty
       beyond the window's edge. Which way the hand moves depends only on
       where the other dots lie relative to the hand.
    2. Convolution + ReLU layers tell the dot kinds apart (unfinished,
       finished, robot) pixel by pixel.
    3. Moment pooling: each feature map is pooled into its mass and its
       first and second moments about the hand (sums of F, F*x, F*y,
       F*(x^2 + y^2)) -- an average pooling weighted by position -- and the
       moments over the mass (the centroid). The mean direction of the
       unfinished tasks and where the robot stands are functions of exactly
       these numbers.
    4. Fully connected layers and the softmax over 8 sectors (000 Fig. 7).

    The strong spatial prior is what lets a few thousand parameters learn the
    human from tens of thousands of scenes without memorising them.
    """

    def __init__(self, size: int = 64, width: int = 8) -> None:
        super().__init__()
        w = width
        lin = (torch.arange(size, dtype=torch.float32) * 2 + 1) / size - 1  # pixel centres, align_corners=False
        gx = lin[None, :].expand(size, size).clone()
        gy = lin[:, None].expand(size, size).clone()
        self.register_buffer("grid_x", gx, persistent=False)
        self.register_buffer("grid_y", gy, persistent=False)
        # Moment weights in the re-centred view (+y up in the world is -row).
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

    def recentre(self, x: torch.Tensor) -> torch.Tensor:
        """Inverted image (background 0) shifted so the blue dot is at the centre."""
        blue = torch.relu(x[:, 0] - torch.maximum(x[:, 1], x[:, 2]))
        mass = blue.sum(dim=(1, 2)).clamp_min(1e-6)
        bx = (blue * self.grid_x).sum(dim=(1, 2)) / mass
        by = (blue * self.grid_y).sum(dim=(1, 2)) / mass
        n = x.shape[0]
        theta = torch.zeros(n, 2, 3, dtype=x.dtype)
        theta[:, 0, 0] = 1.0
        theta[:, 1, 1] = 1.0
        theta[:, 0, 2] = bx
        theta[:, 1, 2] = by
        grid = nn.functional.affine_grid(theta, list(x.shape), align_corners=False)
        return nn.functional.grid_sample(1.0 - x, grid, padding_mode="zeros", align_corners=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.pool(self.features(self.recentre(x))))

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
    ck = torch.load(path, map_location="cpu", weights_only=True)
    meta = ck["meta"]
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
        self._windows: dict[int, Window] = {}

    @classmethod
    def load(cls, weights: str | Path | None = None, standby_distance: float | None = None) -> CNNPredictor:
        path = Path(weights) if weights else SHIPPED
        if not path.is_file():
            raise OSError(f"weights file {path} not found (train them with `twin train-predictor`)")
        torch.set_num_threads(1)
        model, meta = load_checkpoint(path)
        return cls(model, meta, standby_distance)

    def window(self, product: Product) -> Window:
        key = id(product)
        w = self._windows.get(key)
        if w is None:
            w = product_window(product, float(self.meta["half_width"]), int(self.meta["size"]))
            self._windows = {key: w}
        return w

    def probabilities(self, images: np.ndarray) -> np.ndarray:
        """Softmax scores (N, 8) for uint8 images (N, S, S, 3)."""
        with torch.inference_mode():
            return torch.softmax(self.model(to_tensor(images)), dim=1).numpy()

    def predict(self, state: CellState, task_id: str, product: Product) -> Prediction:
        img = render_state(state, task_id, product, self.window(product))
        probs = self.probabilities(img[None])[0]
        k = int(np.argmax(probs))
        pos = offset(product.task(task_id).position, sector_angle(k), self.standby_distance)
        return Prediction(pos, k, tuple(float(p) for p in probs))
