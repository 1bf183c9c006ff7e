# The README's ten-minute job: the default distributed `mpo train` (an embedded local Ray,
# one scene worker per CPU) stopped after 600 s of training, as
#   mpo train --steps 50000000 --time-limit 600 --seed S
# gives it; seeds 0-2, 1000 evaluation episodes per side against the scripted players on
# the same start states. A wall-clock budget: run it alone (--jobs 1), and say which
# machine. Env v1.
#   python benchmarks/paper/run.py usv_ten_minutes --jobs 1
title: "USV duel in ten minutes of training (the default distributed job)"
env: usv
distributed: true
methods:
  default: {algo: mpo, time_limit: 600}
scenes: [auto]
seeds: [0, 1, 2]
steps: 50000000
per_scene: false
train: {}
crossplay: false
speed_level: 3.0
