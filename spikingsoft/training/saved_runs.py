"""What a saved run's recipe meant when it was written: the keys added to the recipe after it take the values that
runs used before those keys existed, not today's defaults, so every committed run resumes and plays as trained.

Below both `ppo` (resuming a run: `PPOConfig.from_dict(..., checkpoint=True)`) and `networks` (playing a run's
actor: `trained_actor`), so neither imports the other for it.
"""

from __future__ import annotations

BEFORE_RECIPE_KEYS = {"distribution": "tanh_normal", "init": "default", "adam_eps": 1e-8, "reward_norm": "scale",
                      "log_std_init": 0.0, "compile": False, "obs_norm_update": "rollout",
                      "mirror": False}
"""What a run whose config lacks these keys (written before 2026-12-17; `mirror`: before 2026-12-21) trained with."""


def saved_recipe(ppo: dict) -> dict:
    """A saved run's `ppo` config with the keys it lacks at the values it trained with (BEFORE_RECIPE_KEYS)."""
    return {**BEFORE_RECIPE_KEYS, **ppo}
