# evaluate.py: the paper's evaluation (1000 episodes, random targets, 50 s limit) of checkpoints or random actions.
defaults:
  - config
  - _self_

checkpoint: null     # a run folder, a checkpoint.pt, a multirun folder (every run in it), or a list [a, b]
policy: trained      # trained: each checkpoint's deterministic policy; sampled: its stochastic policy; random: uniform random actions
episodes: 1000
targets: null        # [[x, y], ...] in m: play exactly these targets, one episode each, instead of eval_seed's draw of `episodes`
batch: 250           # episodes simulated together
eval_seed: 2024      # the evaluation targets: the same for every method
threads: auto        # (the training recipe ppo=sb3 sets 1; evaluation's batched episodes use the cores)
record: 0            # how many of the episodes are recorded for Rerun (one .rrd per episode: recording_<run>_episode_<i>.rrd)
record_every: 10     # substeps between recorded body frames (100 Hz)
record_signals_every: 10   # substeps between recorded neuron/torque samples (100 Hz; 1 = every substep, 10x the file)
video: 0             # how many of the episodes are filmed as MP4 (video_<run>_episode_<i>.mp4; needs the video extra)
video_fps: 25        # frames per second of sim time in the videos
video_size: 480      # the videos' width in pixels (the picture is square, a strip of torques below it)
env:
  time_limit: 50.0

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d}/${now:%H-%M-%S}_${policy}
