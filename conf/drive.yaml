# drive.py: the main config plus the number of random-action env steps.
defaults:
  - config
  - _self_

steps: 4
threads: auto        # (the training recipe ppo=sb3 sets 1)
