# Vanilla RL in torque space. The paper's literal [-50, 50] destroys this soft rod within half a second;
# the default gives the same torque budget as the DTS controller (C_t). torque_limit=50 still runs.
name: torque
torque_limit: 0.1   # N·m
