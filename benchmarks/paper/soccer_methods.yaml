# (b) Soccer, two against two: MPO vs PPO vs MADDPG, 3 seeds (the paper's Fig 7, Table 3).
title: "Soccer: MPO vs PPO vs MADDPG"
env: soccer
methods:
  mpo: {algo: mpo}
  ppo: {algo: ippo}
  maddpg: {algo: maddpg}
scenes: [2]
seeds: [0, 1, 2]
steps: 400000
per_scene: false
# the methods as the paper ran them: without soccer's tuned warm start and scripted
# games (learner/contract/tuned.py), which maddpg could not have
train: {tuned: false, league: {start_env_steps: 0}}  # the league from the first step, as measured
crossplay: true       # blue striker of each method against the red goalie of each method
