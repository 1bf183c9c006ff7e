# (b) Soccer from random weights: MPO vs PPO vs MADDPG, each with the shaping of soccer's
# tuned settings (learner/contract/tuned.py), 3 seeds, the default distributed
# `mpo train --env soccer`, 1.5M env steps, then 1000 episodes per side against the
# scripted players. The tuned settings reach mpo and ippo only, so maddpg gets the same
# env_config here, and a wall-clock budget equal to MPO's run of the same seed, as the
# USV ablation gives it. MPO and PPO are soccer_selector's `mpo` and `ippo` runs.
# The selector on and off is soccer_selector's experiment.
#   python benchmarks/paper/run.py soccer_methods_shaped --jobs 2
title: "Soccer from random weights, shaped: MPO vs PPO vs MADDPG"
env: soccer
distributed: true
methods:
  mpo: {algo: mpo, runs_from: soccer_selector}
  ppo: {algo: ippo, runs_from: soccer_selector}
  maddpg:
    algo: maddpg
    wallclock_of: mpo
    steps: 50000000   # a cap only: the wall-clock of MPO's run ends it
    env_config:
      striker_ball_approach: 0.1
      striker_ball_progress: 0.1
      goalie_ball_progress: 0.05
      shaping_gamma: 1.0
scenes: [auto]
seeds: [0, 1, 2]
steps: 1500000
per_scene: false
train: {}
crossplay: true       # blue striker of each method against the red goalie of each method
