# (d) Soccer with M in {1, 2, 4} scenes, MPO, 3 seeds (the paper's Fig 9).
title: "Soccer: MPO with M = 1, 2, 4 scenes"
env: soccer
methods:
  mpo: {algo: mpo}
scenes: [1, 2, 4]
seeds: [0, 1, 2]
steps: 100000
per_scene: true
steps_per_round: 1024
# the methods as the paper ran them: without soccer's tuned warm start and scripted
# games (learner/contract/tuned.py), which maddpg could not have
train: {tuned: false, league: {start_env_steps: 0}}  # the league from the first step, as measured
crossplay: false
