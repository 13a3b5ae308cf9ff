"""Human-behaviour predictors (000 Sec. III): ``none``, ``rule-v1``, ``cnn-v1``.

``make_predictor(id, product, config)`` builds one; torch and OpenCV are
imported only when ``cnn-v1`` is asked for.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from hrc_errors import UserError
from planner.domain import Product
from planner.plugins import discovered, load
from planner.predictor.base import HumanPredictor, NonePredictor, Prediction, sector_angle, sector_of

GROUP = "hrc_twin.predictors"

# Built-ins are listed here too so a source checkout works without installing. A plugin's entry point
# names a callable ``(product, config) -> HumanPredictor``, imported only when asked for.
BUILTIN: dict[str, str] = {
    "none": "planner.predictor:_make_none",
    "rule-v1": "planner.predictor:_make_rule",
    "cnn-v1": "planner.predictor:_make_cnn",
}
KNOWN = tuple(BUILTIN)


class PredictorError(UserError, ValueError):
    """Unknown predictor id or unusable predictor configuration."""


def _ordered(ids: Iterable[str]) -> list[str]:
    """Built-in ids first, then the plugins' (sorted)."""
    return [*KNOWN, *sorted(k for k in ids if k not in BUILTIN)]


def known_predictors() -> list[str]:
    """Built-in ids first, then those plugins add through the ``hrc_twin.predictors`` entry points."""
    return _ordered(discovered(GROUP, BUILTIN))


def _make_none(product: Product | None, cfg: Mapping[str, Any]) -> HumanPredictor:  # noqa: ARG001
    return NonePredictor()


def _make_rule(product: Product | None, cfg: Mapping[str, Any]) -> HumanPredictor:  # noqa: ARG001
    from planner.predictor.rule import RulePredictor

    return RulePredictor(**_distances(cfg, "rule-v1"))


def _distances(cfg: Mapping[str, Any], pid: str, extra: tuple[str, ...] = (),
               names: tuple[str, ...] = ("standby_distance", "comfort_distance")) -> dict[str, float]:
    """``names`` (distances in metres) checked; any other key (but ``seed`` and ``extra``) refused."""
    import math

    for k in cfg:
        if k not in (*names, "seed", *extra):
            raise PredictorError(f"{pid}: predictor_config.{k}: unknown key (expected {', '.join(names + extra)})")
    out = {}
    for k in names:
        if k in cfg:
            v = cfg[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not 0 <= v <= 5:
                raise PredictorError(f"{pid}: predictor_config.{k}: expected metres in [0, 5], got {v!r}")
            out[k] = float(v)
    return out


def _make_cnn(product: Product | None, cfg: Mapping[str, Any]) -> HumanPredictor:  # noqa: ARG001
    from planner.predictor.cnn import CNNPredictor

    d = _distances(cfg, "cnn-v1", extra=("weights",), names=("standby_distance",))
    weights = cfg.get("weights")
    if weights is not None and not isinstance(weights, str):
        raise PredictorError(f"cnn-v1: predictor_config.weights: expected the path of a .pt file, got {weights!r}")
    return CNNPredictor.load(weights, standby_distance=d.get("standby_distance"))


def make_predictor(predictor_id: str, product: Product | None = None,
                   config: Mapping[str, Any] | None = None) -> HumanPredictor:
    """Build a predictor by id (the registry: built-ins and ``hrc_twin.predictors`` entry points).

    Args:
        predictor_id: ``none``, ``rule-v1``, ``cnn-v1`` or a plugin's id.
        product: The product to predict for (unused by the built-ins but part of the contract).
        config: Options: ``standby_distance``, ``comfort_distance`` (rule-v1 and cnn-v1),
            ``weights`` (cnn-v1, a ``.pt`` path; default the shipped ``cnn_v1.pt``).

    Raises:
        PredictorError: for an unknown id, listing the known ones, or a plugin that fails to load.
    """
    factory = load(GROUP, predictor_id, BUILTIN, "predictor", PredictorError, order=_ordered)
    return factory(product, dict(config or {}))


__all__ = ["GROUP", "KNOWN", "known_predictors", "HumanPredictor", "Prediction", "PredictorError", "make_predictor", "sector_angle", "sector_of"]
