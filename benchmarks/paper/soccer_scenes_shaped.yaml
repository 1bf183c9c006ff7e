# (d) Soccer from random weights: MPO with M = 1, 2, 4 scenes at soccer's tuned settings
# (learner/contract/tuned.py: the shaping, SoccerTwos' update, the league from the first
# step), 3 seeds, the distributed `mpo train --env soccer --scenes M`, 1.5M env steps per
# run whatever M (so a curve against wall-clock says whether more scenes learn faster), then
# 1000 episodes per side against the scripted players.
#   python benchmarks/paper/run.py soccer_scenes_shaped --jobs 1   # one at a time: wall-clock
title: "Soccer from random weights, shaped: MPO with M = 1, 2, 4 scenes"
env: soccer
distributed: true
methods:
  mpo: {algo: mpo}
scenes: [1, 2, 4]
seeds: [0, 1, 2]
steps: 1500000
per_scene: false
train: {}
crossplay: false
