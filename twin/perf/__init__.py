"""Performance figures ``twin bench --all`` reports: FMU round trip, rhc-v1 latency and the predictors,
kinematic-evaluator episodes, CAN round trips. Part of the product so that ``twin bench`` never imports
the repository's ``benchmarks/`` scripts (which import these instead)."""
