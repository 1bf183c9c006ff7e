# (a) The USV duel: MPO against the paper's baselines, PPO (ippo) and MADDPG, 3 seeds.
# The paper's Fig 6 (learning curves) and Table 2 (cross-play). M = 2 scenes, as the paper.
title: "USV duel: MPO vs PPO vs MADDPG"
env: usv
methods:
  mpo: {algo: mpo}
  ppo: {algo: ippo}
  maddpg: {algo: maddpg}
scenes: [2]
seeds: [0, 1, 2]
steps: 1000000        # env steps per run (times --budget); ~72 min for the 9 runs on 2 cores
per_scene: false      # steps and steps_per_round are per run, whatever M
train: {league: {start_env_steps: 0}}  # shared by every run; the league from the first step, as measured
crossplay: true       # attacker of each method against the defender of each method
speed_level: 3.0     # figures: the first update at which the attacker's training return reaches this
