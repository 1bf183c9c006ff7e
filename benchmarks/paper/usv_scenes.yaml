# (c) The USV duel with M in {1, 2, 4} scenes, MPO, 3 seeds (the paper's Fig 8).
# As in the paper, each round holds the episodes of all M scenes: a run with M scenes
# collects M x 1024 env steps per update, for the same number of updates, so a larger M
# means more data per update (and more compute), as "the larger M, the more Markov
# sequences can be obtained at each moment".
title: "USV duel: MPO with M = 1, 2, 4 scenes"
env: usv
methods:
  mpo: {algo: mpo}
scenes: [1, 2, 4]
seeds: [0, 1, 2]
steps: 250000         # env steps per scene (times --budget): M = 4 runs 1M
per_scene: true
steps_per_round: 1024 # per scene
train: {league: {start_env_steps: 0}}  # the league from the first step, as measured
crossplay: false
speed_level: 3.0     # figures: the first update at which the attacker's training return reaches this
