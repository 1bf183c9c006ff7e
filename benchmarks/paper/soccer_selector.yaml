# Soccer from random weights, soccer's tuned settings (learner/contract/tuned.py: the shaping,
# SoccerTwos' update): does the effective-trajectory selector pay where it has donors? With
# one network per kind (the tuned `policy_mapping: kind`) both teams play the same policies,
# so the league seats no snapshot and the selector has no donor: `mpo` and `no-selector`
# train alike, and their difference is the seeds' noise. With a network per team and kind
# (`team_kind`, the league from the first step) the other team's striker and goalie play at
# the same time (Sec. 4.3's "other policies at time t"), and the league's snapshots too. Each against the same without the selector, and PPO with a local critic. The default
# distributed `mpo train --env soccer`, 1.5M env steps (where the pilots' strikers reached
# 7.5-12.5 % against the scripted goalie), then 1000 episodes per side against the scripted
# players.
#   python benchmarks/paper/run.py soccer_selector --jobs 2
title: "Soccer from random weights: the selector with snapshot and concurrent donors"
env: soccer
distributed: true
methods:
  mpo: {algo: mpo}                                                  # the tuned default
  no-selector: {algo: mpo, selector: {enabled: false}}
  team-kind: {algo: mpo, policy_mapping: team_kind}                 # concurrent donors too
  team-kind-concurrent: {algo: mpo, policy_mapping: team_kind, selector: {donors: concurrent}}
  team-kind-no-selector: {algo: mpo, policy_mapping: team_kind, selector: {enabled: false}}
  ippo: {algo: ippo}
scenes: [auto]
seeds: [0, 1, 2]
steps: 1500000
per_scene: false
train: {}
crossplay: false
