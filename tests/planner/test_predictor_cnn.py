"""cnn-v1: the shipped weights on fresh FMU scenes, the moment pooling, the training loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planner.domain import CellState, WorkerState
from planner.predictor import make_predictor
from planner.predictor.base import sector_angle
from planner.predictor.cnn import SHIPPED, DirectionCNN
from planner.predictor.image import Window, render
from planner.predictor.train import predict_labels, split_indices, train
from twin.apps.predictor_data import generate
from twin.core.scenario import load

needs_fmu = pytest.mark.usefixtures("built_fmu")

# The shipped weights score 0.852 on their own held-out split of 14 400 scenes (planner/predictor/cnn_v1.json;
# rule-v1 0.760 there). On 400 fresh scenes one standard error is ~1.8 points: 0.78 is about four below, and far
# above chance (0.125), the first product-centred weights (0.78 on their split) or a network that lost its geometry.
# The paired lead over rule-v1 (9 points on the split, ~2 points standard error here) must stay above 3 points.
THRESHOLD = 0.78
LEAD_OVER_RULE = 0.03


@needs_fmu
def test_shipped_weights_score_a_fresh_test_set() -> None:
    data = generate(400, seed=777)
    pred = make_predictor("cnn-v1")
    labels = predict_labels(pred.model, data.images)
    acc = float((labels == data.labels).mean())
    rule = float((data.rule_labels == data.labels).mean())
    assert acc >= THRESHOLD, (acc, rule)
    assert acc >= rule + LEAD_OVER_RULE, (acc, rule)


def test_shipped_weights_are_small_and_predict_in_the_sector() -> None:
    assert SHIPPED.is_file() and SHIPPED.stat().st_size < 5 * 2**20
    product = load("hdd").product
    pred = make_predictor("cnn-v1")
    state = CellState(t=0.0, done=frozenset(), remaining=product.ids,
                      workers={"human": WorkerState(False, (0.8, 0.0, 0.1)),
                               "robot": WorkerState(False, (0.3, -0.25, 0.3))})
    p = pred.predict(state, "1", product)
    assert p.probs is not None and len(p.probs) == 8 and sum(p.probs) == pytest.approx(1.0, abs=1e-5)
    assert p.direction == int(np.argmax(p.probs))
    t = product.task("1").position
    ang = sector_angle(p.direction)
    d = pred.standby_distance
    assert p.position == pytest.approx((t[0] + d * math.cos(ang), t[1] + d * math.sin(ang), t[2]))
    assert torch.get_num_threads() == 1


def test_pooling_measures_positions_from_the_hand_with_y_up() -> None:
    """Moment pooling: a feature at 15 px right of and 30 px above the centre has that centroid."""
    net = DirectionCNN()
    f = torch.zeros(1, 1, 64, 64)
    f[0, 0, 32 - 30, 32 + 15] = 1.0  # row 2 is near the top: +y in the world
    mass, mx, my, m2, cx, cy, c2 = net.pool(f)[0].tolist()
    px = 2 / 64  # one pixel in the [-1, 1] pooling grid
    assert mx / mass == pytest.approx((15 + 0.5) * px, abs=1e-6)
    assert my / mass == pytest.approx((30 - 0.5) * px, abs=1e-6)
    assert m2 / mass == pytest.approx(((15 + 0.5) * px) ** 2 + ((30 - 0.5) * px) ** 2, rel=1e-5)
    assert cx / mx == pytest.approx(cy / my)  # the centroid keeps the direction from the hand
    # A scene image puts the hand in the middle pixel, so directions are about the hand.
    img = render(Window(0.1, 0.2), np.array([[0.1, 0.2], [0.25, 0.5]]), np.array([False, False]), 0, (0.0, 0.0))
    assert all(tuple(int(v) for v in img[r, c]) == (255, 0, 0) for r in (31, 32) for c in (31, 32))
    assert (img[:32] != img[32:][::-1]).any()  # the other dot is above: not mirror-symmetric
    blue = (255.0 - img[:, :, 1].astype(float)) * (img[:, :, 0] == 255)
    rows, cols = np.indices(blue.shape)
    centre = ((blue * rows).sum() / blue.sum(), (blue * cols).sum() / blue.sum())
    assert centre == pytest.approx((31.5, 31.5), abs=0.15)  # the hand's dot is centred


def test_training_is_seeded_and_learns() -> None:
    rng = np.random.default_rng(0)
    n = 600
    images = np.full((n, 64, 64, 3), 255, dtype=np.uint8)
    labels = rng.integers(0, 8, n)
    win = Window(0.0, 0.0)
    for i in range(n):  # a toy rule: the label is the sector of a black dot seen from the blue one
        ang = sector_angle(int(labels[i]))
        xy = np.array([[0.0, 0.0], [0.2 * math.cos(ang), 0.2 * math.sin(ang)]])
        images[i] = render(win, xy, np.array([False, False]), 0, (0.3, 0.3))
    a = train(images, labels, seed=1, epochs=3)
    b = train(images, labels, seed=1, epochs=3)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k])
    te = a.split.test
    assert (predict_labels(a.model, images[te]) == labels[te]).mean() > 0.6
    s = split_indices(1000, 0)
    assert (len(s.train), len(s.val), len(s.test)) == (700, 150, 150)
    assert len(set(s.train) | set(s.val) | set(s.test)) == 1000


def test_weights_for_another_image_layout_are_refused_in_one_line(tmp_path) -> None:
    """Weights trained on the first, product-centred images would predict nonsense on today's: say so."""
    from planner.predictor.cnn import save_checkpoint

    old = tmp_path / "old.pt"
    save_checkpoint(old, DirectionCNN(), {"size": 64, "width": 8, "half_width": 0.32})
    with pytest.raises(OSError, match=r"old\.pt: trained on scenario images 'v1'.*retrain them"):
        make_predictor("cnn-v1", config={"weights": str(old)})
