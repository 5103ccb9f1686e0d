"""Tasks for zero-shot planning: a reward on (predicted) states, batched, plus the navigation
metrics of the paper's evaluation protocol (spec section 7).

A task is any callable ``reward(obs (..., obs_dim)) -> (...)`` that JAX can trace; for planning
many goals at once it can be a pytree (``flax.struct.dataclass``) whose array fields are mapped
over. ``GoalNavigation`` is the paper's task:

- dense:  r(u) = -||g - u||
- sparse, released (default): r(u) = 5 * 1[||u - g|| < 2], the released planner's score of
  predicted states (the weight matters with MPPI's softmax temperature 10);
- sparse, unit: r(u) = 1[||u - g|| <= 1.5], the paper's text.

Success and steps-to-goal are measured at 1.5 whichever reward planned.

with u the x-y position. Write your own the same way, e.g.
``lambda obs: -jnp.abs(obs[..., 0] - 5.0)`` to run along x to x = 5.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

REACH_RADIUS = 1.5
"""Distance at which a goal counts as reached (steps-to-goal, success; the unit sparse reward)."""

MAX_GOALS = 1_000
"""The most goals one navigation call (``zero_shot.navigate``, ``dads evaluate --num-random``) takes:
one episode (an environment) per goal at once; the paper's protocols have 4 to 48, random-goals 20
by default."""
MAX_STEPS = 100_000
"""The most steps of a navigation episode (``dads plan/evaluate --steps``): ``--episode-length``'s
bound (``config.UPPER_BOUNDS``)."""
MAX_SEEDS = 1_000
"""The most seeds per goal of ``dads evaluate --seeds``."""

SPARSE_REWARDS = {"released": (2.0, 5.0, True), "unit": (REACH_RADIUS, 1.0, False)}
"""Sparse planning rewards by name: (radius, weight, strict <). 'released': 5 * 1[d < 2]
(dads_off.py); 'unit': 1[d <= 1.5]."""


@struct.dataclass
class GoalNavigation:
    """Reach ``goal`` (x, y) with the x-y position at observation dims ``xy_dims``. Sparse:
    ``weight * 1[d < eps]`` (``strict``) or ``weight * 1[d <= eps]``; see ``sparse_goal``."""

    goal: jax.Array
    xy_dims: tuple[int, ...] = struct.field(pytree_node=False, default=(0, 1))
    sparse: bool = struct.field(pytree_node=False, default=False)
    eps: float = struct.field(pytree_node=False, default=REACH_RADIUS)
    weight: float = struct.field(pytree_node=False, default=1.0)
    strict: bool = struct.field(pytree_node=False, default=False)

    def __call__(self, obs: jax.Array) -> jax.Array:
        u = obs[..., jnp.asarray(self.xy_dims)]
        d = jnp.linalg.norm(self.goal - u, axis=-1)
        if not self.sparse:
            return -d
        inside = d < self.eps if self.strict else d <= self.eps
        return self.weight * inside.astype(jnp.float32)


def goal_task(goal: jax.Array, xy_dims: tuple[int, ...], sparse: bool = False,
              sparse_reward: str = "released") -> GoalNavigation:  # fmt: skip
    """The navigation task: dense, or sparse with a reward named in ``SPARSE_REWARDS``."""
    if not sparse:
        return GoalNavigation(goal, xy_dims=xy_dims)
    if sparse_reward not in SPARSE_REWARDS:
        raise ValueError(f"sparse reward must be one of {', '.join(SPARSE_REWARDS)}, got {sparse_reward!r}")
    eps, weight, strict = SPARSE_REWARDS[sparse_reward]
    return GoalNavigation(goal, xy_dims=xy_dims, sparse=True, eps=eps, weight=weight, strict=strict)


GOAL_LIMIT = 1e6
"""Largest goal coordinate ``parse_goal`` takes (metres): far beyond any arena or episode, and small
enough that the goal, its distances and its norm stay finite in float32 (1e308 parses as a
float64 but is inf in float32, which made Delta NaN)."""


def parse_goal(text: str) -> tuple[float, float]:
    """'10,-5' -> (10.0, -5.0); raises ValueError with a one-line message otherwise (not two
    numbers, not finite, or a coordinate beyond ``GOAL_LIMIT``)."""
    parts = text.split(",")
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        values = ()
    if len(values) != 2 or not all(np.isfinite(values)):
        raise ValueError(f"--goal must be two finite numbers 'x,y', got {text!r}")
    if max(abs(v) for v in values) > GOAL_LIMIT:
        raise ValueError(f"--goal coordinates must be within +-{GOAL_LIMIT:g} m (finite in float32 "
                         f"with room for distances), got {text!r}")  # fmt: skip
    return values  # type: ignore[return-value]


def arena_refusal(goals, env: str, arena_size: float, radius: float = REACH_RADIUS) -> str | None:
    """Why goals (n, 2) cannot be reached on the point-mass, whose x and y are clipped to
    [-arena_size, arena_size]: a coordinate more than ``radius`` beyond the wall (None when every
    goal is reachable, and for other environments, which have no walls)."""
    if env != "point-mass":
        return None
    g = np.abs(np.asarray(goals, float).reshape(-1, 2))
    if not len(g) or g.max() <= arena_size + radius:
        return None
    far = np.asarray(goals, float).reshape(-1, 2)[g.max(1).argmax()]
    return (f"goal ({far[0]:g}, {far[1]:g}) lies outside the point-mass arena [-{arena_size:g}, "
            f"{arena_size:g}]^2 by more than the {radius:g} m that counts as reached: it cannot be "
            "reached")  # fmt: skip


def eval_navigation(metrics: list[dict[str, float]]) -> dict[str, float]:
    """The training-time columns ``eval_delta``, ``eval_success`` (the fraction of episodes that
    ``reached`` their goal: the paper's "success"), ``eval_final_distance``: the mean over episodes
    of ``navigation_metrics``."""
    columns = {"eval_delta": "delta", "eval_success": "reached", "eval_final_distance": "final_distance"}
    return {column: float(np.mean([r[m] for r in metrics])) for column, m in columns.items()}


def navigation_metrics(positions: np.ndarray, goal: np.ndarray,
                       radius: float = REACH_RADIUS) -> dict[str, float]:  # fmt: skip
    """Metrics of one fixed-horizon episode.

    Args:
        positions: (H, 2), the x-y positions u_1..u_H (after each step).
        goal: (2,), the goal g.
        radius: the reach radius in metres.

    Returns:
        A dict of floats:

        - ``delta``: (1/H) sum_t ||g - u_t|| / ||g|| (lower is better; the code reports -delta;
          NaN for a goal at the origin);
        - ``steps_to_goal``: first step t (1-based) with ||g - u_t|| <= radius, NaN if never;
        - ``final_distance``: ||g - u_H||;
        - ``reached``: 1.0 if the goal was reached within ``radius`` at *some* step, even when
          the episode ends farther away (the paper's and the released code's "success");
        - ``final_success``: 1.0 if the *last* position is within ``radius`` of the goal.
    """
    positions, goal = np.asarray(positions, float), np.asarray(goal, float)
    d = np.linalg.norm(goal - positions, axis=-1)
    reached = np.flatnonzero(d <= radius)
    return {
        "delta": float(d.mean() / np.linalg.norm(goal)) if np.linalg.norm(goal) > 0 else float("nan"),
        "steps_to_goal": float(reached[0] + 1) if len(reached) else float("nan"),
        "final_distance": float(d[-1]),
        "reached": float(len(reached) > 0),
        "final_success": float(d[-1] <= radius),
    }


def speed_floor_delta(goal_distance: float, speed: float, steps: int) -> float:
    """The Delta of ``navigation_metrics`` for a straight run at ``speed`` (m per step) from the
    start to a goal ``goal_distance`` away, holding the goal once there: u_t at min(t * speed, D)
    along the line for t = 1..H (``steps``), so Delta = (1/H) sum_t (D - min(t * speed, D)) / D.
    The floor that the skills' own speed sets on Delta (e.g. a 14 m goal at 0.1 m/step in 200
    steps: 0.35). 1.0 for a speed of 0 and NaN for a goal at the start, as ``navigation_metrics``."""
    if not goal_distance > 0:
        return float("nan")
    t = np.arange(1, int(steps) + 1, dtype=float)
    remaining = goal_distance - np.minimum(t * max(float(speed), 0.0), goal_distance)
    return float(remaining.mean() / goal_distance)
