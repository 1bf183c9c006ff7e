# Soccer from random weights: the goalie, the weak player of the tuned settings (67-69 %
# clean sheets against the scripted goalie's 84 % after an hour). `goalie_ball_guard` pays
# it, potential-based, for nearing the segment from the centre of its goal to the ball
# (standing between the ball and the goal), beside the tuned shaping. The default
# distributed `mpo train --env soccer`, 1M env steps, then 1000 episodes per side against
# the scripted players.
#   python benchmarks/paper/run.py soccer_goalie --jobs 2
title: "Soccer from random weights: the goalie paid for guarding its goal"
env: soccer
distributed: true
methods:
  mpo: {algo: mpo}                                                    # the tuned default
  guard-0.05: {algo: mpo, env_config: {goalie_ball_guard: 0.05}}
scenes: [auto]
seeds: [0, 1, 2]
steps: 1000000
per_scene: false
train: {}
crossplay: false
