"""Human-behaviour predictors (000 Sec. III): ``none``, ``rule-v1``, ``cnn-v1``.

``make_predictor(id, product, config)`` builds one; torch and OpenCV are
imported only when ``cnn-v1`` is asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from hrc_errors import UserError
from planner.domain import Product
from planner.predictor.base import HumanPredictor, NonePredictor, Prediction, sector_angle, sector_of

KNOWN = ("none", "rule-v1", "cnn-v1")


class PredictorError(UserError, ValueError):
    """Unknown predictor id or unusable predictor configuration."""


def make_predictor(predictor_id: str, product: Product | None = None,
                   config: Mapping[str, Any] | None = None) -> HumanPredictor:
    """Build a predictor by id.

    Args:
        predictor_id: One of ``none``, ``rule-v1``, ``cnn-v1``.
        product: The product to predict for (unused by the built-ins but part of the contract).
        config: Options: ``standby_distance``, ``comfort_distance`` (rule-v1 and cnn-v1),
            ``weights`` (cnn-v1, a ``.pt`` path; default the shipped ``cnn_v1.pt``).

    Raises:
        PredictorError: for an unknown id, listing the known ones.
    """
    cfg = dict(config or {})
    if predictor_id == "none":
        return NonePredictor()
    if predictor_id == "rule-v1":
        from planner.predictor.rule import RulePredictor

        return RulePredictor(**{k: float(cfg[k]) for k in ("standby_distance", "comfort_distance") if k in cfg})
    if predictor_id == "cnn-v1":
        from planner.predictor.cnn import CNNPredictor

        return CNNPredictor.load(cfg.get("weights"), standby_distance=cfg.get("standby_distance"))
    raise PredictorError(f"unknown predictor {predictor_id!r}; known: {', '.join(KNOWN)}")


__all__ = ["KNOWN", "HumanPredictor", "Prediction", "PredictorError", "make_predictor", "sector_angle", "sector_of"]
