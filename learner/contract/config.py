"""Every setting of a training run, validated before anything runs.

Each field's comment says what it is and, where it reproduces the paper, which
section. ``TrainConfig.from_dict`` raises ``ConfigError`` with one line naming
the field on an unknown key, a wrong type or a value out of range.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

ALGOS = ("mpo", "ippo", "maddpg")
RATIO_MODES = ("ratio", "difference")
OWN_MODES = ("all", "effective")
DONOR_MODES = ("all", "concurrent")
BORROWED_WEIGHTS = ("ratio", "vtrace")
SELECTOR_MODES = ("borrow", "sil")
OWN_WEIGHT_ON = ("surrogate", "advantage")
CRITICS = ("central", "local")
BEHAVIOUR_CORRECTIONS = ("none", "vtrace")
LR_SCHEDULES = ("constant", "linear")
PFSP_MODES = ("hard", "variance", "uniform")


class ConfigError(ValueError):
    """A bad setting; the message is one line that names the field."""


@dataclass
class PPOConfig:
    # Adam learning rate, actor and critic (1e-3 until USV env v1: with it the entropy
    # collapsed; 3e-4 with ent_coef 0.01 kept it near 1.9 and beat it at 1M env steps)
    lr: float = 3e-4
    lr_schedule: str = "linear"  # "constant" or "linear" (annealed to 0 over the budget)
    gamma: float = 0.99  # discount
    gae_lambda: float = 0.95  # GAE lambda; 1.0 is the paper's Eq. 6 (Monte-Carlo return - V)
    ratio_mode: str = "ratio"  # "ratio": exp(logp - logp_old); "difference": p - p_old (Sec. 4.3)
    clip_eps: float | None = (
        None  # clip range; None: 0.2 (ratio) or 0.05 (difference, the authors')
    )
    epochs: int = 5  # passes over the round's data per update
    minibatch_size: int = 256  # transitions per gradient step
    vf_coef: float = 0.5  # value loss weight
    ent_coef: float = 0.01  # entropy bonus weight (keeps exploration alive; was 0)
    # "linear": the entropy weight annealed to 0 with the lr (ML-Agents' beta_schedule): a
    # constant 0.01 pushed the Gaussians' sigma past the action range (clipped actions make
    # a wider sigma nearly free) in long runs; "constant": ent_coef throughout
    ent_schedule: str = "linear"
    max_grad_norm: float = 0.5  # gradient-norm clip
    # "separate": actor and critic clipped each to max_grad_norm (at initialisation the
    # critic's gradient dominates, and one joint clip scaled the actor's step by 0.2-0.3);
    # "joint": one clip over both (CleanRL's)
    grad_clip: str = "separate"
    norm_adv: bool = True  # normalise advantages per policy batch
    # width of the three hidden layers (the authors used 512; Sec. 4.2). 128 since USV env v1:
    # an update costs 0.4 s instead of 1.1-1.2 s at 256 (one 4,096-step round, one thread),
    # and the default distributed job, learner-bound at 256, collects 5,500 env steps/s
    # instead of 3,000 on 2 cores
    hidden: int = 128
    layers: int = 3  # hidden layers of actor and critic (Sec. 4.2)
    critic: str = "central"  # "central": own + all other obs of the scene (CTDE); "local"
    init_log_std: float = -0.5  # initial log std of Gaussian actors
    # weight of a penalty on Gaussian means beyond the action bounds (ppo_loss.bound_loss:
    # the mean over a minibatch of the squared excess, summed over action dimensions; rl_games'
    # bounds_loss). The env clips the sampled action, so a mean far outside its bounds acts as
    # the bound does and its noise teaches nothing; 0: off
    bound_coef: float = 0.0
    # True: the policies of one architecture train together, their networks stacked (one
    # batched matmul per layer for all of them, one fused Adam step; learner/algo/ppo_fast.py):
    # the same minibatches, losses, clips and Adam steps per policy as False, the plain loop
    # of train_batch per policy (equal to float tolerance: tests/learner/algo/test_ppo_fast.py);
    # 1.2 x its samples/s by CPU time on the 2-core machine, one thread (see README)
    fast_update: bool = True
    # how a policy's own steps enter the batch. "none": PPO's ratio against the weights that
    # acted them (behaviour log-probs) and GAE. "vtrace": as borrowed steps with
    # selector.borrowed_weight "vtrace" (its rho_bar, c_bar): V-trace's targets and advantages,
    # the surrogate's ratio against the learner at the update's start, times the truncated
    # importance weight (IMPALA; the proximal policy of decoupled PPO, Hilton et al. 2021).
    # The distributed runtime trains episodes acted by weights up to max_policy_lag versions
    # old: at the update's start 28-35 % of the default job's own steps lie outside the clip
    # range (``<policy>/selector/own_start_clipfrac``). On-policy steps are GAE's either way.
    # Measured at 3M env steps (docs/results.md): it halves the KL per update, and does not pay
    behaviour_correction: str = "none"

    def eps(self) -> float:
        if self.clip_eps is not None:
            return self.clip_eps
        return 0.2 if self.ratio_mode == "ratio" else 0.05

    def check(self) -> None:
        _one_of("ppo.lr_schedule", self.lr_schedule, LR_SCHEDULES)
        _one_of("ppo.ent_schedule", self.ent_schedule, LR_SCHEDULES)
        _one_of("ppo.ratio_mode", self.ratio_mode, RATIO_MODES)
        _one_of("ppo.critic", self.critic, CRITICS)
        _one_of("ppo.behaviour_correction", self.behaviour_correction, BEHAVIOUR_CORRECTIONS)
        _one_of("ppo.grad_clip", self.grad_clip, ("separate", "joint"))
        _positive("ppo.lr", self.lr)
        _in_unit("ppo.gamma", self.gamma)
        _in_unit("ppo.gae_lambda", self.gae_lambda)
        if self.clip_eps is not None:
            _positive("ppo.clip_eps", self.clip_eps)
        for name in ("epochs", "minibatch_size", "hidden", "layers"):
            _positive(f"ppo.{name}", getattr(self, name))
        for name in ("vf_coef", "ent_coef", "max_grad_norm", "bound_coef"):
            _non_negative(f"ppo.{name}", getattr(self, name))


@dataclass
class SelectorConfig:
    """The effective-trajectory selector (Sec. 4.3; the authors' MDPPO code)."""

    enabled: bool = True  # off: each policy trains on its own trajectories only (PPO baseline)
    aux_top_fraction: float = 0.4  # auxiliary: return in the top 40 % of the round, per kind
    share_ratio: float = 1.0  # borrowed transitions at most this times the policy's own
    own: str = "all"  # "all" own trajectories, or "effective" only (stricter reading)
    min_prob: float = 1e-7  # ratio mode: drop borrowed steps the learner finds this unlikely
    # whom a policy borrows from: "all" policies of its kind in the round, the league's frozen
    # snapshots included (our reading, SPEC); "concurrent" only the policies playing now (the
    # population's other members, the other team's), never a snapshot: Sec. 4.3's
    # "trajectories ... from agents controlled by other policies at time t"
    donors: str = "all"
    # borrow only from donors whose weights are at most this many versions older than the
    # learner's (a snapshot "<pid>@v<n>" is version n); 0: no limit. Bounds how far off-policy
    # borrowed data is, as max_policy_lag bounds a policy's own episodes; not in the paper,
    # whose donors play at the same time (Sec. 4.3: "other policies at time t")
    max_donor_age: int = 0
    # how a borrowed step enters the PPO batch. "vtrace" (the default): IMPALA's V-trace
    # (Espeholt et al. 2018, Sec. 4.1-4.2): its value target and advantage from V-trace with
    # rho = min(rho_bar, pi / mu) and traces c = lambda min(c_bar, pi / mu), pi the learner at
    # the update's start; its surrogate is on-policy style (ratio pi_theta / pi, clipped as
    # PPO's) times rho as a fixed weight. "ratio": as an own step would, its surrogate's ratio
    # pi_theta / mu against the donor's log-probs mu and its targets from GAE (the default
    # until 2026-12-23; docs/results.md compares the two). No effect with mode "sil"
    borrowed_weight: str = "vtrace"
    rho_bar: float = 1.0  # V-trace's truncation of the importance weights (IMPALA: 1)
    c_bar: float = 1.0  # V-trace's truncation of the traces (IMPALA: 1; <= rho_bar)
    # what the effective trajectories are for. "borrow": others' join the PPO batch (Sec. 4.3,
    # as read above). "sil": self-imitation (Oh et al. 2018, "Self-Imitation Learning", Eq.
    # 1-3): the PPO batch holds the policy's own trajectories only, and after the PPO epochs
    # sil_epochs passes of minibatches over the effective trajectories, own and borrowed (as
    # chosen above), train sil_coef x (-log pi(a|s) max(R - V(s), 0) + sil_value_coef x
    # 0.5 max(R - V(s), 0)^2), R the discounted return: they are imitated only where the
    # return beats the critic's value
    mode: str = "borrow"
    sil_coef: float = 1.0  # weight of the self-imitation loss
    sil_value_coef: float = 0.01  # its value term's weight (SIL's beta^sil, 0.01)
    sil_epochs: int = 1  # passes over the effective trajectories per update
    # the paper's two criteria as weights on the policy's own trajectories (Sec. 4.3: "fed
    # with effective trajectories from agents that it controls"): an own complete or
    # auxiliary step's surrogate weighs own_weight times a plain one's, the own steps' weights
    # scaled to a mean of 1 (the step size unchanged; borrowed steps keep theirs). Acts with
    # one policy per kind, where nobody is borrowed from. 1: every own step alike
    own_weight: float = 1.0
    # where own_weight acts: "surrogate", as a fixed weight of the step's surrogate after the
    # advantages are normalised (their weighted mean is then positive: measured at 3M env
    # steps, the entropy collapsed and the attacker lost about 10 points); "advantage", on the
    # advantage before the normalisation, which centres the weighted advantages again (level
    # with own_weight 1 at 3M env steps; docs/results.md)
    own_weight_on: str = "surrogate"

    def check(self) -> None:
        _one_of("selector.own", self.own, OWN_MODES)
        _in_unit("selector.aux_top_fraction", self.aux_top_fraction)
        _non_negative("selector.share_ratio", self.share_ratio)
        _in_unit("selector.min_prob", self.min_prob)
        _one_of("selector.donors", self.donors, DONOR_MODES)
        _non_negative("selector.max_donor_age", self.max_donor_age)
        _one_of("selector.borrowed_weight", self.borrowed_weight, BORROWED_WEIGHTS)
        _positive("selector.rho_bar", self.rho_bar)
        _positive("selector.c_bar", self.c_bar)
        _one_of("selector.mode", self.mode, SELECTOR_MODES)
        _non_negative("selector.sil_coef", self.sil_coef)
        _non_negative("selector.sil_value_coef", self.sil_value_coef)
        _positive("selector.sil_epochs", self.sil_epochs)
        _positive("selector.own_weight", self.own_weight)
        _one_of("selector.own_weight_on", self.own_weight_on, OWN_WEIGHT_ON)


@dataclass
class LeagueConfig:
    """The self-play league (``learner/algo/league.py``): frozen snapshots of every policy,
    opponents drawn from them (ML-Agents' ghost trainer, AlphaStar's PFSP) and Elo ratings.
    Not in the paper, whose scenes always pit the newest policies against each other."""

    enabled: bool = True  # off: every episode is the newest policies against each other
    # env steps trained before the league starts: until then the run is as with enabled:
    # false (newest against newest, no snapshot, no league Elo). A league from the first
    # step cost the default job's attacker 7.7 points at its 3M env steps (5 seeds,
    # docs/results.md); the one-hour runs (8-28M env steps) are where it was measured to
    # pay. 0: from the start
    start_env_steps: int = 5_000_000
    snapshot_every: int = 10  # updates between snapshots (ML-Agents' save_steps)
    pool_size: int = 10  # snapshots kept per policy, oldest dropped first (ML-Agents' window)
    # of the pool_size, this many of a side's snapshots with the highest league Elo are kept
    # however old (AlphaStar keeps its past players); the oldest of the others are dropped
    # first. 0: the window of the newest alone
    keep_best: int = 0
    # fraction of episodes of the newest policies against each other, every side learning
    # (ML-Agents' play_against_latest_model_ratio); the others: one side learns
    latest_ratio: float = 0.5
    scripted_ratio: float = 0.0  # fraction of episodes against the env's scripted players
    # how a snapshot opponent is drawn, x the learner's win rate against it (AlphaStar):
    # "hard" (1 - x)^pfsp_power, "variance" x (1 - x), "uniform"
    pfsp: str = "hard"
    pfsp_power: float = 2.0
    elo_k: float = 16.0  # Elo K-factor (ML-Agents: 1, chess: 16-32)
    initial_rating: float = 1200.0  # Elo of a new latest or scripted player

    def check(self) -> None:
        for name in ("snapshot_every", "pool_size"):
            _positive(f"league.{name}", getattr(self, name))
        _non_negative("league.start_env_steps", self.start_env_steps)
        _non_negative("league.keep_best", self.keep_best)
        if self.keep_best >= self.pool_size:
            raise ConfigError(
                f"league.keep_best: must be < pool_size ({self.pool_size}), so that the pool "
                f"keeps a newest snapshot; got {self.keep_best!r}"
            )
        _in_unit("league.latest_ratio", self.latest_ratio)
        _in_unit("league.scripted_ratio", self.scripted_ratio)
        if self.latest_ratio + self.scripted_ratio > 1.0 + 1e-12:
            raise ConfigError(
                f"league.scripted_ratio: must be <= 1 - latest_ratio = "
                f"{1.0 - self.latest_ratio:g}, got {self.scripted_ratio!r}"
            )
        _one_of("league.pfsp", self.pfsp, PFSP_MODES)
        _positive("league.pfsp_power", self.pfsp_power)
        _positive("league.elo_k", self.elo_k)
        if not math.isfinite(self.initial_rating):
            raise ConfigError(f"league.initial_rating: must be finite, got {self.initial_rating!r}")


@dataclass
class ImitationConfig:
    """A warm start: before the first update, every policy behaviour-clones the env's
    scripted players (``learner/algo/imitation.py``; ML-Agents' behavioral_cloning, the
    pretraining of DAPG). Not in the paper. On mpo and ippo, for envs with scripted players."""

    episodes: int = 0  # demonstration episodes, every agent scripted (0: no warm start)
    epochs: int = 10  # passes over the demonstrations
    minibatch_size: int = 512
    lr: float = 1e-3  # Adam learning rate of the cloning (its own optimiser)
    value: bool = True  # the critics too, on the demonstrations' discounted returns

    def check(self) -> None:
        _non_negative("imitation.episodes", self.episodes)
        for name in ("epochs", "minibatch_size", "lr"):
            _positive(f"imitation.{name}", getattr(self, name))


@dataclass
class MADDPGConfig:
    """The MADDPG baseline (Lowe et al. 2017), as the paper compares against."""

    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.99
    tau: float = 0.01  # Polyak factor of the target networks
    buffer_size: int = 200_000  # joint transitions kept in the replay buffer
    batch_size: int = 512
    updates_per_round: int = 64  # gradient steps per policy after each round
    warmup_steps: int = 2_000  # env steps collected before the first gradient step
    noise_std: float = 0.2  # exploration noise, fraction of half the Box action range
    gumbel_tau: float = 1.0  # Gumbel-softmax temperature for Discrete actions
    hidden: int = 256
    layers: int = 3
    max_grad_norm: float = 0.5

    def check(self) -> None:
        for name in ("actor_lr", "critic_lr", "tau", "gumbel_tau"):
            _positive(f"maddpg.{name}", getattr(self, name))
        _in_unit("maddpg.gamma", self.gamma)
        _in_unit("maddpg.tau", self.tau)
        for name in ("buffer_size", "batch_size", "updates_per_round", "hidden", "layers"):
            _positive(f"maddpg.{name}", getattr(self, name))
        for name in ("warmup_steps", "noise_std", "max_grad_norm"):
            _non_negative(f"maddpg.{name}", getattr(self, name))


@dataclass
class RuntimeConfig:
    """The distributed runtime: the learner service and the scene workers."""

    host: str = "127.0.0.1"  # the learner's gRPC bind address; 0.0.0.0 to serve other nodes
    port: int = 0  # 0: any free port
    tls_cert: str = ""  # PEM certificate and key: serve TLS instead of plain TCP
    tls_key: str = ""
    tls_ca: str = ""  # PEM the scene workers trust; empty: tls_cert itself (self-signed)
    max_episode_bytes: int = 32 * 1024 * 1024  # a bigger episode is refused (RESOURCE_EXHAUSTED)
    # calls the learner serves at once (a thread each, made as needed): a scene worker holds
    # two (its weights stream and its push stream), so 1024 serve 510 workers; a call
    # beyond the limit is refused with RESOURCE_EXHAUSTED (the scene retries with backoff)
    max_calls: int = 1024
    # the buffer holds this many rounds at most; pushes wait beyond it (backpressure): a
    # little over one round lets the workers fill the next round while an update runs
    buffer_rounds: float = 1.25
    # scene workers start an episode only when the learner has promised it room in the
    # buffer (learner/service/credits.py); false: the older protocol, where they pause on a
    # buffer_full notice and episodes that find the buffer full are refused (overflow)
    credits: bool = True
    learner_gpus: float = 0.0  # GPUs of the learner actor (its torch device becomes cuda)
    # torch threads of the update on CPU (the learner actor and each rank): 1 leaves the
    # other cores to the scene workers; more where the machine has cores to spare
    learner_threads: int = 1
    # processes the PPO update is spread over (learner/service/ranks.py, data parallel with
    # torch.distributed): the learner actor and learner_ranks - 1 helper actors, each with
    # learner_gpus GPUs; 1: the update in the learner actor alone
    learner_ranks: int = 1
    scene_cpus: float = 1.0  # CPUs reserved per scene worker actor
    worker_max_restarts: int = 10  # Ray restarts of a crashed scene worker before giving up
    # the driver's restarts of a learner that died (its process or its node), each from the
    # last checkpoint; one more death ends the run with the advice to resume it
    learner_max_restarts: int = 3
    ingest_only: bool = False  # benchmark mode: accept and count episodes, never train
    status_interval: float = 0.5  # seconds between the driver's status polls
    # --autoscale MIN:MAX: scene workers follow the cluster's free CPUs (learner/autoscale.py)
    autoscale_min: int = 0  # 0: off
    autoscale_max: int = 0
    autoscale_interval: float = 5.0  # seconds between the autoscaler's decisions
    stop_timeout: float = 60.0  # a worker scaled away has this long to finish its episode

    def check(self) -> None:
        _non_negative("runtime.port", self.port)
        if self.port > 65535:
            raise ConfigError(f"runtime.port: must be <= 65535, got {self.port}")
        if bool(self.tls_cert) != bool(self.tls_key):
            raise ConfigError("runtime.tls_cert: TLS needs both tls_cert and tls_key")
        _positive("runtime.max_episode_bytes", self.max_episode_bytes)
        if not 8 <= self.max_calls <= 65536:
            raise ConfigError(f"runtime.max_calls: must be within [8, 65536], got {self.max_calls}")
        _positive("runtime.buffer_rounds", self.buffer_rounds)
        _non_negative("runtime.learner_gpus", self.learner_gpus)
        if not 1 <= self.learner_threads <= 1024:
            raise ConfigError(
                f"runtime.learner_threads: must be within [1, 1024], got {self.learner_threads}"
            )
        if not 1 <= self.learner_ranks <= 1024:
            raise ConfigError(
                f"runtime.learner_ranks: must be within [1, 1024], got {self.learner_ranks}"
            )
        _non_negative("runtime.scene_cpus", self.scene_cpus)
        _non_negative("runtime.worker_max_restarts", self.worker_max_restarts)
        _non_negative("runtime.learner_max_restarts", self.learner_max_restarts)
        _positive("runtime.status_interval", self.status_interval)
        if (self.autoscale_min or self.autoscale_max) and not (
            1 <= self.autoscale_min <= self.autoscale_max
        ):
            raise ConfigError(
                "runtime.autoscale_min: expected 1 <= autoscale_min <= autoscale_max, got "
                f"{self.autoscale_min} and {self.autoscale_max}"
            )
        _positive("runtime.autoscale_interval", self.autoscale_interval)
        _non_negative("runtime.stop_timeout", self.stop_timeout)


@dataclass
class TrainConfig:
    env: str = "usv"  # "usv", "soccer" or "gym:<id>"
    env_config: dict = field(default_factory=dict)  # keyword overrides of the env's config
    algo: str = "mpo"  # "mpo" (Sec. 4), "ippo" (the PPO baseline), "maddpg"
    scenes: int = 4  # M parallel scenes (Sec. 4.1)
    steps: int = 3_000_000  # budget: env steps over all scenes (5-6 min on 2 cores, distributed)
    time_limit: float = 0.0  # or stop after this many seconds of training (0: no limit)
    seed: int = 0  # seeds the networks, the scenes and the league; evaluation uses it too
    steps_per_round: int = 4_096  # env steps of complete episodes between updates
    policy_mapping: str = (
        "auto"  # "auto", "kind", "team_kind" or "agent" (learner.contract.mapping)
    )
    population: int = 1  # policies per kind (or kind and team), different initial weights
    max_policy_lag: int = 1  # episodes acted by older weights than this are not trained on
    # the env's scripted players as an opponent pool (0: pure self-play, as in the paper):
    # the fraction of training episodes in which one agent, drawn at random, is scripted;
    # or per agent, {agent: fraction}, the fraction of episodes in which that agent is
    # scripted (one agent at most an episode): {attacker: 0.2} has the defender play the
    # scripted attacker in 20 % of its episodes, and the attacker only self-play
    scripted_opponents: float | dict = 0.0
    eval_episodes: int = 200  # episodes per side against the scripted opponents at the end
    # during training, every eval_every rounds (0: never): eval_every_episodes episodes per
    # side against the scripted players, logged as eval/<agent>/success_rate (the curves
    # that matter: against fixed opponents, not self-play returns)
    eval_every: int = 20
    eval_every_episodes: int = 50
    # every video_every rounds (0: never): one evaluation episode per side against the
    # scripted players, rendered with its HUD, to TensorBoard as eval/<agent>/video
    # (an animated GIF in the Images tab, in the run tb/videos)
    video_every: int = 0
    checkpoint_every: int = 10  # rounds between checkpoints (and one at the end; 0: none)
    # also a checkpoint once this many seconds have passed since the last one (0: by rounds
    # only): bounds in wall-clock the training a learner's restart loses
    checkpoint_seconds: float = 0.0
    ppo: PPOConfig = field(default_factory=PPOConfig)
    selector: SelectorConfig = field(default_factory=SelectorConfig)
    league: LeagueConfig = field(default_factory=LeagueConfig)
    maddpg: MADDPGConfig = field(default_factory=MADDPGConfig)
    imitation: ImitationConfig = field(default_factory=ImitationConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)

    def check(self) -> None:
        _one_of("algo", self.algo, ALGOS)
        import envs

        try:
            envs.validate_name(self.env)
        except ValueError as err:
            raise ConfigError(str(err)) from None
        _one_of("policy_mapping", self.policy_mapping, ("auto", "kind", "team_kind", "agent"))
        for name in ("scenes", "steps", "steps_per_round", "population"):
            _positive(name, getattr(self, name))
        for name in (
            "max_policy_lag",
            "eval_episodes",
            "checkpoint_every",
            "seed",
            "eval_every",
            "video_every",
        ):
            _non_negative(name, getattr(self, name))
        self._check_scripted_opponents()
        _non_negative("time_limit", self.time_limit)
        _non_negative("checkpoint_seconds", self.checkpoint_seconds)
        _positive("eval_every_episodes", self.eval_every_episodes)
        if self.scripted_share() > 0 and self.algo == "maddpg":
            raise ConfigError(
                "scripted_opponents: maddpg's critics need every agent's policy; use 0"
            )
        if self.scripted_share() > 0 and ":" in self.env:
            raise ConfigError(f"scripted_opponents: env {self.env!r} has no scripted players")
        self.ppo.check()
        self.selector.check()
        self.league.check()
        if self.league.enabled and self.scripted_share() > 0:
            raise ConfigError(
                "scripted_opponents: with the league on, say league.scripted_ratio instead "
                "(or league.enabled: false)"
            )
        if self.league.scripted_ratio > 0 and (self.algo == "maddpg" or ":" in self.env):
            raise ConfigError(
                "league.scripted_ratio: needs an env with scripted players and an "
                "on-policy algorithm (mpo, ippo)"
            )
        self.maddpg.check()
        if self.runtime.learner_ranks > 1 and self.algo == "maddpg":
            raise ConfigError(
                "runtime.learner_ranks: the data-parallel update is PPO's (mpo, ippo); use 1"
            )
        if self.runtime.learner_ranks > 1 and self.selector.mode != "borrow":
            raise ConfigError(
                "runtime.learner_ranks: the data-parallel update has no self-imitation "
                "steps; selector.mode 'sil' needs 1"
            )
        self.imitation.check()
        if self.imitation.episodes > 0 and (self.algo == "maddpg" or ":" in self.env):
            raise ConfigError(
                "imitation.episodes: needs an env with scripted players and an on-policy "
                "algorithm (mpo, ippo)"
            )
        self.runtime.check()

    def scripted_share(self) -> float:
        """The fraction of training episodes with a scripted agent (``scripted_opponents``)."""
        share = self.scripted_opponents
        return math.fsum(share.values()) if isinstance(share, dict) else share

    def _check_scripted_opponents(self) -> None:
        share = self.scripted_opponents
        if not isinstance(share, dict):
            _in_unit("scripted_opponents", share)
            return
        for agent, fraction in share.items():
            if not isinstance(agent, str) or not agent:
                raise ConfigError(f"scripted_opponents: an agent's name, got {agent!r}")
            if isinstance(fraction, bool) or not isinstance(fraction, int | float):
                raise ConfigError(
                    f"scripted_opponents.{agent}: expected a fraction, got {fraction!r}"
                )
            _in_unit(f"scripted_opponents.{agent}", fraction)
        if self.scripted_share() > 1.0 + 1e-12:
            raise ConfigError(
                "scripted_opponents: the fractions add up to more than 1 (one agent at most "
                f"an episode), got {share!r}"
            )

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> TrainConfig:
        cfg = _build(cls, data or {}, prefix="")
        cfg.check()
        return cfg

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def with_algo_defaults(self) -> TrainConfig:
        """``ippo`` is PPO with a local critic and no selector (the paper's baseline);
        ``maddpg`` trains without the league."""
        if self.algo == "ippo":
            self.ppo.critic = "local"
            self.selector.enabled = False
        if self.algo == "maddpg":
            self.league.enabled = False  # its replay buffer is its pool of past opponents
        return self


def merge(
    base: dict[str, Any], override: dict[str, Any], env_config_by_key: bool = False
) -> dict[str, Any]:
    """Nested dict update: ``override`` wins, sub-dicts merged key by key; ``env_config``
    replaced whole unless ``env_config_by_key``."""
    out = dict(base)
    for key, value in override.items():
        deep = env_config_by_key or key != "env_config"
        if isinstance(value, dict) and isinstance(out.get(key), dict) and deep:
            out[key] = merge(out[key], value, env_config_by_key)
        else:
            out[key] = value
    return out


def _build(cls, data: Any, prefix: str):
    if not isinstance(data, dict):
        raise ConfigError(f"{prefix.rstrip('.') or 'config'}: expected a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            raise ConfigError(f"{prefix}{key}: unknown setting; known: {', '.join(sorted(names))}")
    kwargs = {}
    for key, value in data.items():
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            kwargs[key] = _build(hint, value, f"{prefix}{key}.")
        else:
            kwargs[key] = _coerce(f"{prefix}{key}", value, hint)
    return cls(**kwargs)


def _coerce(name: str, value: Any, hint: Any) -> Any:
    options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    if value is None and type(None) in options:
        return None
    for t in options:
        if t is bool and isinstance(value, bool):
            return value
        if t is int and isinstance(value, int) and not isinstance(value, bool):
            return value
        if t is float and isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if t in (str, dict) and isinstance(value, t):
            return value
    wanted = " or ".join(getattr(t, "__name__", str(t)) for t in options)
    raise ConfigError(f"{name}: expected {wanted}, got {value!r}")


def _one_of(name: str, value: Any, options: tuple) -> None:
    if value not in options:
        raise ConfigError(f"{name}: unknown value {value!r}; choose one of {', '.join(options)}")


def _positive(name: str, value: float) -> None:
    if not value > 0:
        raise ConfigError(f"{name}: must be > 0, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not value >= 0:
        raise ConfigError(f"{name}: must be >= 0, got {value!r}")


def _in_unit(name: str, value: float) -> None:
    if not 0 <= value <= 1:
        raise ConfigError(f"{name}: must be within [0, 1], got {value!r}")
