"""Skill priors p(z): continuous Uniform(-1, 1)^D or discrete one-hot of D skills."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np


@dataclass(frozen=True)
class SkillPrior:
    """p(z). ``kind`` is 'continuous' (Uniform(-1,1)^dim) or 'discrete' (one-hot of dim skills)."""

    kind: str
    dim: int

    @property
    def discrete(self) -> bool:
        return self.kind == "discrete"

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        """Skills of shape ``shape + (dim,)``, drawn independently."""
        if self.discrete:
            idx = jax.random.randint(key, shape, 0, self.dim)
            return jax.nn.one_hot(idx, self.dim)
        return jax.random.uniform(key, shape + (self.dim,), minval=-1.0, maxval=1.0)

    def sample_np(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Host-side sampling for collection: (n, dim) float32."""
        if self.discrete:
            return np.eye(self.dim, dtype=np.float32)[rng.integers(0, self.dim, n)]
        return rng.uniform(-1.0, 1.0, (n, self.dim)).astype(np.float32)

    def all_skills(self) -> jax.Array:
        """Discrete only: the (dim, dim) identity, every skill once (for the exact marginal)."""
        if not self.discrete:
            raise ValueError("all_skills() is defined for discrete skills only")
        return jnp.eye(self.dim)

    def grid(self, n: int) -> np.ndarray:
        """Evaluation skills: every discrete skill; for continuous skills a grid over [-1,1]^D
        (1-D: n points; 2-D: floor(sqrt(n))^2 points; higher D: n seeded uniform draws)."""
        if self.discrete:
            return np.eye(self.dim, dtype=np.float32)
        if self.dim == 1:
            return np.linspace(-1, 1, n, dtype=np.float32)[:, None]
        if self.dim == 2:
            side = max(2, int(np.sqrt(n)))
            g = np.linspace(-1, 1, side, dtype=np.float32)
            return np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
        return np.random.default_rng(0).uniform(-1, 1, (n, self.dim)).astype(np.float32)
