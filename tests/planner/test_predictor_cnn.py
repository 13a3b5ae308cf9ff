"""cnn-v1: the shipped weights on fresh FMU scenes, the re-centring layer, the training loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planner.domain import CellState, WorkerState
from planner.predictor import make_predictor
from planner.predictor.base import sector_angle
from planner.predictor.cnn import SHIPPED, DirectionCNN, to_tensor
from planner.predictor.image import Window, render
from planner.predictor.train import predict_labels, split_indices, train
from twin.predictor_data import DEFAULT_FMU, generate
from twin.scenario import load

needs_fmu = pytest.mark.skipif(not DEFAULT_FMU.is_file(), reason="human-motion FMU not built (make fmu)")

# The shipped weights score 0.779 on their own held-out split of 4 500 scenes (planner/predictor/cnn_v1.json;
# rule-v1 0.770 there). On 400 fresh scenes one standard error is ~2 points: 0.70 is about four below,
# and far above chance (0.125) or a network that lost its geometry.
THRESHOLD = 0.70


@needs_fmu
def test_shipped_weights_score_a_fresh_test_set() -> None:
    data = generate(400, seed=777)
    pred = make_predictor("cnn-v1")
    labels = predict_labels(pred.model, data.images)
    acc = float((labels == data.labels).mean())
    rule = float((data.rule_labels == data.labels).mean())
    assert acc >= THRESHOLD, (acc, rule)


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


def test_recentre_puts_the_human_task_in_the_middle() -> None:
    win = Window(0.0, 0.0)
    img = render(win, np.array([[0.15, -0.1], [0.0, 0.2]]), np.array([False, False]), 0, (-0.2, 0.0))
    x = DirectionCNN().recentre(to_tensor(img[None]))[0]  # inverted: blue (B=1,G=0,R=0) -> (0, 1, 1)
    c = x[:, 31:33, 31:33].mean(dim=(1, 2))
    assert c[0] < 0.2 and c[1] > 0.8 and c[2] > 0.8
    # The black dot 0.15 m left of and 0.3 m above the blue one (1 cm per pixel) keeps that offset.
    black = x.min(dim=0).values
    row, col = divmod(int(black.argmax()), 64)
    assert abs(row - (32 - 30)) <= 1 and abs(col - (32 - 15)) <= 1, (row, col)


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
