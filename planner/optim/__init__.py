"""Multi-objective optimisers and their utilities: Pareto archive, hypervolume, PSO-Pareto (001), NSGA-II."""

from planner.optim.pareto import (
    Archive,
    Normaliser,
    dominates,
    grid_density,
    hypervolume,
    hypervolume_2d,
    nondominated_mask,
)

__all__ = ["Archive", "Normaliser", "dominates", "grid_density", "hypervolume", "hypervolume_2d", "nondominated_mask"]
