"""Names of the fields of a trajectory, used alike by the scene runner, the wire
format (``protos/``), the buffer and the loss. One place, one spelling."""

OBS = "obs"  # [T, obs_dim] float32: the agent's local observation before each step
ACTIONS = "actions"  # [T, act_dim] float32 (Box) or [T] int64 (Discrete)
LOGP = "logp"  # [T, K] float32: behaviour log-probs, per action dimension (K = act_dim) or K = 1
REWARDS = "rewards"  # [T] float32
TERMINATED = "terminated"  # [T] bool
TRUNCATED = "truncated"  # [T] bool
SUCCESS = "success"  # [T] bool: info["success"] at each step (True only at a winning last step)
LAST_OBS = "last_obs"  # [obs_dim] float32: the observation after the last step (bootstrap)

STEP_COLUMNS = (OBS, ACTIONS, LOGP, REWARDS, TERMINATED, TRUNCATED, SUCCESS)
ALL_COLUMNS = (*STEP_COLUMNS, LAST_OBS)

# Columns the learner derives from an episode (never on the wire).
CRITIC_OBS = "critic_obs"  # [T + 1, critic_dim]: own obs then the others', fixed order
ADVANTAGES = "advantages"
RETURNS = "returns"
VALUES = "values"
BORROWED = "borrowed"  # [T] bool: step comes from another policy's trajectory
