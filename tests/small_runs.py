"""Test helper: the train.py overrides of a training small enough for a subprocess test (4 snakes at 20 Hz, 4-step
rollouts of 16 frames, one epoch, one thread), with the default recipe or Stable-Baselines3's."""

SMALL = ["ppo=smoke", "num_envs=4", "env.control_hz=20", "ppo.steps_per_env=4", "ppo.time_limit=0.4",
         "ppo.minibatch_size=8", "ppo.epochs=1", "threads=1"]

SMALL_SB3 = ["ppo=sb3", *SMALL[1:], "env.compile=false"]
"""SMALL with Stable-Baselines3's PPO."""
