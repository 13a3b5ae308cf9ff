"""002 (Lou et al.): multi-objective hybrid grey wolf planning over AND/OR graphs.

``model`` -- complexity (Eq. 1, Table I), ergonomics (Eq. 2, Table II),
objectives Eq. (3)-(5), constraints Eq. (6)-(17); ``encoding`` -- the
four-vector wolf and its repairing decoder (Fig. 2, Sec. III-C); ``optimizer``
-- MOGWO archive, grid leader selection, hybrid updates; ``front`` -- a
solved, sorted front; ``pick`` -- choosing a plan from it; ``planner`` --
``mohgwo-v1`` and the plan follower shared with ``fixed-plan-v1``.
"""

from planner.mohgwo.model import excluded_ids, goal_reached
from planner.mohgwo.planner import MohgwoPlanner, PlanFollower

__all__ = ["MohgwoPlanner", "PlanFollower", "excluded_ids", "goal_reached"]
