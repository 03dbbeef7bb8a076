# Vanilla RL in torque space. The default gives the same torque budget as the DTS controller (C_t); the paper's
# literal bound is torque_limit=50 (it trains here, after early rollouts that destroy nearly every episode).
name: torque
torque_limit: 0.1   # N·m
