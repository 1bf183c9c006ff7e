# (a') The USV duel with MPO's selector given something to share: a population of two
# policies per kind (scene s is played by member s % 2; complete and auxiliary trajectories
# are shared between the members). Same M, budget, seeds and evaluation as usv_methods, so
# its table compares with that experiment's; member 0 is evaluated.
title: "USV duel: MPO with a population of 2 per kind"
env: usv
methods:
  mpo-pop2: {algo: mpo, population: 2}
scenes: [2]
seeds: [0, 1, 2]
steps: 1000000
per_scene: false
train: {league: {start_env_steps: 0}}  # the league from the first step, as measured
crossplay: false
speed_level: 3.0
