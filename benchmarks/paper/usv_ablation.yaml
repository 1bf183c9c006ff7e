# The ablation: which part of MPO earns what. Each method is MPO (env v1, the
# league, the defaults) with one part taken away or changed; same M, budget, seeds and
# evaluation as usv_methods, whose MPO and PPO runs this experiment shares (runs_from).
title: "USV duel: ablation of MPO's parts"
env: usv
methods:
  mpo: {algo: mpo, runs_from: usv_methods}                       # everything on
  ppo: {algo: ippo, runs_from: usv_methods}                      # local critic, no selector
  local-critic: {algo: mpo, ppo: {critic: local}}                # selector on, critic local
  no-selector: {algo: mpo, selector: {enabled: false}}           # central critic, no selector
  population-2: {algo: mpo, population: 2}                       # two policies per kind
  no-league: {algo: mpo, league: {enabled: false}}               # newest against newest only
scenes: [2]
seeds: [0, 1, 2]
steps: 1000000
per_scene: false
train: {league: {start_env_steps: 0}}  # the league from the first step, as measured
crossplay: false
speed_level: 3.0
