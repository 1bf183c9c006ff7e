# The ablation at the README's default budget: the default distributed `mpo train` (an
# embedded local Ray, one scene worker per CPU), 3M env steps, seeds 0-4, 1000 evaluation
# episodes per side against the scripted players (a method with fewer seeds trained so far
# is evaluated on those). The first method is the reference of the
# differences table (it minus each other). Env v1.
#   python benchmarks/paper/run.py usv_default_budget --jobs 1
# The default's league waits 5M env steps (league.start_env_steps), so within 3M the
# default job plays no league: `no-league` trains as it does (tests/learner/service/
# test_league_play.py checks it update for update) and is the reference. The methods with
# `start_env_steps: 0` have the league from the first step (the default before 2026-12-24).
title: "USV duel at the default budget (3M env steps, distributed): the selector and the league"
env: usv
distributed: true
methods:
  no-league: {algo: mpo, league: {enabled: false}}                 # the default at 3M
  vtrace: {algo: mpo, selector: {borrowed_weight: vtrace}, league: {start_env_steps: 0}}  # + league
  no-selector: {algo: mpo, selector: {enabled: false}, league: {start_env_steps: 0}}  # + league
  ratio: {algo: mpo, selector: {borrowed_weight: ratio}, league: {start_env_steps: 0}}  # + league
  # the default without each part, and the paper's baselines (maddpg never has a league)
  no-selector-no-league: {algo: mpo, selector: {enabled: false}, league: {enabled: false}}
  ippo: {algo: ippo, league: {enabled: false}}                      # local critic, no selector
  maddpg: {algo: maddpg, wallclock_of: no-league}                   # no-league's wall-clock
  # without the league the selector has no donor (it trains as no-selector-no-league);
  # readings of it that act on a policy's own trajectories:
  sil-no-league: {algo: mpo, selector: {mode: sil}, league: {enabled: false}}  # self-imitation
  # the two criteria as weights on the own trajectories: an effective step weighs 3 plain ones
  own-weight-3: {algo: mpo, selector: {own_weight: 3.0}, league: {enabled: false}}
  # the same weights on the advantages before their normalisation (centred again)
  own-weight-3-adv: {algo: mpo, selector: {own_weight: 3.0, own_weight_on: advantage}, league: {enabled: false}}
  # the default job with its own stale steps (acted by the previous weights) V-traced
  vtrace-own: {algo: mpo, ppo: {behaviour_correction: vtrace}, league: {enabled: false}}
  # a population of two per kind, no league: the selector's donors are the other member of
  # the same kind playing now (Sec. 4.3: "other policies at time t"), against its control
  pop2-concurrent: {algo: mpo, population: 2, selector: {donors: concurrent}, league: {enabled: false}}
  pop2-no-selector: {algo: mpo, population: 2, selector: {enabled: false}, league: {enabled: false}}
  # the default job with a penalty on Gaussian means beyond the action bounds [-1, 1]
  # (ppo.bound_coef; rl_games' bounds loss): the defender's rudder mean sits beyond them
  # 78 % of the time in the default job (seed 0), where its noise teaches nothing
  bound-0.1: {algo: mpo, ppo: {bound_coef: 0.1}, league: {enabled: false}}
  bound-1: {algo: mpo, ppo: {bound_coef: 1.0}, league: {enabled: false}}
  # the defender paid for keeping the attacker from the target (reward_scales.guard: the
  # attacker's target_progress with the sign turned), beside or instead of `closing`, which
  # pays it for nearing the attacker (pursuit); the timeout is the defender's win
  guard: {algo: mpo, env_config: {reward_scales: {guard: 0.1}}, league: {enabled: false}}
  guard-no-closing: {algo: mpo, env_config: {reward_scales: {guard: 0.1, closing: 0.0}}, league: {enabled: false}}
  # the scripted players as a share of the opponents (scripted_opponents), no league: with
  # a fraction, one agent (uniform) is scripted in that share of the episodes, so each side
  # meets the scripted other side in half of it; per agent, only the attacker is scripted,
  # so only the defender meets another attacker than its own
  scripted-0.4: {algo: mpo, scripted_opponents: 0.4, league: {enabled: false}}
  scripted-attacker-0.3: {algo: mpo, scripted_opponents: {attacker: 0.3}, league: {enabled: false}}
  # diagnostics of the defender: trained against the scripted attacker alone (a best
  # response to it; the attacker does not train), and the default job with twice the budget
  best-response-defender: {algo: mpo, scripted_opponents: {attacker: 1.0}, league: {enabled: false}}
  no-league-6m: {algo: mpo, steps: 6000000, league: {enabled: false}}
scenes: [auto]
seeds: [0, 1, 2, 3, 4]
steps: 3000000
per_scene: false
train: {}
crossplay: false
speed_level: 3.0
