# The ablation at the README's default budget: the default distributed `mpo train` (an
# embedded local Ray, one scene worker per CPU), 3M env steps, seeds 0-4, 1000 evaluation
# episodes per side against the scripted players (a method with fewer seeds trained so far
# is evaluated on those). The first method is the reference of the
# differences table (it minus each other). Env v1.
#   python benchmarks/paper/run.py usv_default_budget --jobs 1
title: "USV duel at the default budget (3M env steps, distributed): the selector's readings"
env: usv
distributed: true
methods:
  vtrace: {algo: mpo, selector: {borrowed_weight: vtrace}}         # IMPALA's truncated weights
  no-selector: {algo: mpo, selector: {enabled: false}}             # no borrowing
  ratio: {algo: mpo, selector: {borrowed_weight: ratio}}           # PPO ratio vs the donor
  no-league: {algo: mpo, league: {enabled: false}}                 # newest against newest only
scenes: [auto]
seeds: [0, 1, 2, 3, 4]
steps: 3000000
per_scene: false
train: {}
crossplay: false
speed_level: 3.0
