# The target-reaching task (Section III).
time_limit: 50.0            # s; the paper evaluates with 50 s
control_hz: 2.0             # agent decisions per second (500 substeps of 1 ms each)
target_center: [4.0, 0.0]
target_radius: 8.0          # targets uniform over this disk
success_radius: 0.25        # the target's radius
reward_tiers: [[0.25, 10.0], [0.5, 5.0], [1.0, 1.0]]   # r1: [distance, reward], nearest tier wins
goal_distance: 0.1          # r2 = goal_bonus when l < goal_distance
goal_bonus: 250.0
destruction_penalty: -5000.0
end_at_touch: true          # the touch ends the episode (evaluation); training sets ppo.end_at_touch
compile: true               # torch.compile the torch inner substep (10-60 s the first time; env.kernel=torch or cuda_graph)
kernel: auto                # inner loop: fused (one C++ call per env step, CPU), cuda_graph (GPU), torch, or auto
