# The selector study: MPO's borrowing of effective trajectories read several ways, against
# MPO without the selector. Env v1, the league and every other default as in usv_methods;
# M = 2, 1M env steps, seeds 0-2, 1000 evaluation episodes per side.
# The league's snapshots are the only donors with one policy per kind, so borrowed steps
# are another, older policy's behaviour; the variants treat that differently. Each variant
# names its borrowed_weight where it borrows, so that it trains as it did on 2026-12-19 (when
# "ratio" was the default).
title: "USV duel: the effective-trajectory selector, read several ways"
env: usv
methods:
  mpo: {algo: mpo, selector: {borrowed_weight: ratio}}             # borrow, PPO ratio vs the donor
  no-selector: {algo: mpo, selector: {enabled: false}}             # no borrowing
  vtrace: {algo: mpo, selector: {borrowed_weight: vtrace}}         # IMPALA's truncated weights
  age-10: {algo: mpo, selector: {max_donor_age: 10, borrowed_weight: ratio}}  # donors <= 10 versions old
  sil: {algo: mpo, selector: {mode: sil}}                          # self-imitation on effective ones
scenes: [2]
seeds: [0, 1, 2]
steps: 1000000
per_scene: false
train: {league: {start_env_steps: 0}}  # the league from the first step, as measured
crossplay: false
speed_level: 3.0
