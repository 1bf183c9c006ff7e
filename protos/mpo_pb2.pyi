from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Tensor(_message.Message):
    __slots__ = ("dtype", "shape", "data")
    DTYPE_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    dtype: str
    shape: _containers.RepeatedScalarFieldContainer[int]
    data: bytes
    def __init__(self, dtype: _Optional[str] = ..., shape: _Optional[_Iterable[int]] = ..., data: _Optional[bytes] = ...) -> None: ...

class AgentTrajectory(_message.Message):
    __slots__ = ("agent", "policy_id", "version", "obs", "actions", "logp", "rewards", "terminated", "truncated", "success", "last_obs", "outcome", "columns")
    AGENT_FIELD_NUMBER: _ClassVar[int]
    POLICY_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    OBS_FIELD_NUMBER: _ClassVar[int]
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    LOGP_FIELD_NUMBER: _ClassVar[int]
    REWARDS_FIELD_NUMBER: _ClassVar[int]
    TERMINATED_FIELD_NUMBER: _ClassVar[int]
    TRUNCATED_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_FIELD_NUMBER: _ClassVar[int]
    LAST_OBS_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    COLUMNS_FIELD_NUMBER: _ClassVar[int]
    agent: str
    policy_id: str
    version: int
    obs: Tensor
    actions: Tensor
    logp: Tensor
    rewards: Tensor
    terminated: Tensor
    truncated: Tensor
    success: Tensor
    last_obs: Tensor
    outcome: str
    columns: Columns
    def __init__(self, agent: _Optional[str] = ..., policy_id: _Optional[str] = ..., version: _Optional[int] = ..., obs: _Optional[_Union[Tensor, _Mapping]] = ..., actions: _Optional[_Union[Tensor, _Mapping]] = ..., logp: _Optional[_Union[Tensor, _Mapping]] = ..., rewards: _Optional[_Union[Tensor, _Mapping]] = ..., terminated: _Optional[_Union[Tensor, _Mapping]] = ..., truncated: _Optional[_Union[Tensor, _Mapping]] = ..., success: _Optional[_Union[Tensor, _Mapping]] = ..., last_obs: _Optional[_Union[Tensor, _Mapping]] = ..., outcome: _Optional[str] = ..., columns: _Optional[_Union[Columns, _Mapping]] = ...) -> None: ...

class Columns(_message.Message):
    __slots__ = ("steps", "obs_dim", "action_dim", "logp_dim", "data")
    STEPS_FIELD_NUMBER: _ClassVar[int]
    OBS_DIM_FIELD_NUMBER: _ClassVar[int]
    ACTION_DIM_FIELD_NUMBER: _ClassVar[int]
    LOGP_DIM_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    steps: int
    obs_dim: int
    action_dim: int
    logp_dim: int
    data: bytes
    def __init__(self, steps: _Optional[int] = ..., obs_dim: _Optional[int] = ..., action_dim: _Optional[int] = ..., logp_dim: _Optional[int] = ..., data: _Optional[bytes] = ...) -> None: ...

class Episode(_message.Message):
    __slots__ = ("scene_id", "worker_id", "incarnation", "episode_index", "trajectories")
    SCENE_ID_FIELD_NUMBER: _ClassVar[int]
    WORKER_ID_FIELD_NUMBER: _ClassVar[int]
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    EPISODE_INDEX_FIELD_NUMBER: _ClassVar[int]
    TRAJECTORIES_FIELD_NUMBER: _ClassVar[int]
    scene_id: int
    worker_id: str
    incarnation: str
    episode_index: int
    trajectories: _containers.RepeatedCompositeFieldContainer[AgentTrajectory]
    def __init__(self, scene_id: _Optional[int] = ..., worker_id: _Optional[str] = ..., incarnation: _Optional[str] = ..., episode_index: _Optional[int] = ..., trajectories: _Optional[_Iterable[_Union[AgentTrajectory, _Mapping]]] = ...) -> None: ...

class EpisodeBatch(_message.Message):
    __slots__ = ("episodes",)
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    episodes: _containers.RepeatedScalarFieldContainer[bytes]
    def __init__(self, episodes: _Optional[_Iterable[bytes]] = ...) -> None: ...

class EpisodeBlock(_message.Message):
    __slots__ = ("worker_id", "incarnation", "scene_id", "episode_index", "agents")
    WORKER_ID_FIELD_NUMBER: _ClassVar[int]
    INCARNATION_FIELD_NUMBER: _ClassVar[int]
    SCENE_ID_FIELD_NUMBER: _ClassVar[int]
    EPISODE_INDEX_FIELD_NUMBER: _ClassVar[int]
    AGENTS_FIELD_NUMBER: _ClassVar[int]
    worker_id: str
    incarnation: str
    scene_id: _containers.RepeatedScalarFieldContainer[int]
    episode_index: _containers.RepeatedScalarFieldContainer[int]
    agents: _containers.RepeatedCompositeFieldContainer[AgentBlock]
    def __init__(self, worker_id: _Optional[str] = ..., incarnation: _Optional[str] = ..., scene_id: _Optional[_Iterable[int]] = ..., episode_index: _Optional[_Iterable[int]] = ..., agents: _Optional[_Iterable[_Union[AgentBlock, _Mapping]]] = ...) -> None: ...

class AgentBlock(_message.Message):
    __slots__ = ("agent", "policy_id", "version", "outcome", "steps", "obs_dim", "action_dim", "logp_dim", "data")
    AGENT_FIELD_NUMBER: _ClassVar[int]
    POLICY_ID_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    OBS_DIM_FIELD_NUMBER: _ClassVar[int]
    ACTION_DIM_FIELD_NUMBER: _ClassVar[int]
    LOGP_DIM_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    agent: str
    policy_id: _containers.RepeatedScalarFieldContainer[str]
    version: _containers.RepeatedScalarFieldContainer[int]
    outcome: _containers.RepeatedScalarFieldContainer[str]
    steps: _containers.RepeatedScalarFieldContainer[int]
    obs_dim: int
    action_dim: int
    logp_dim: int
    data: bytes
    def __init__(self, agent: _Optional[str] = ..., policy_id: _Optional[_Iterable[str]] = ..., version: _Optional[_Iterable[int]] = ..., outcome: _Optional[_Iterable[str]] = ..., steps: _Optional[_Iterable[int]] = ..., obs_dim: _Optional[int] = ..., action_dim: _Optional[int] = ..., logp_dim: _Optional[int] = ..., data: _Optional[bytes] = ...) -> None: ...

class PushSummary(_message.Message):
    __slots__ = ("accepted", "stale", "overflow")
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    STALE_FIELD_NUMBER: _ClassVar[int]
    OVERFLOW_FIELD_NUMBER: _ClassVar[int]
    accepted: int
    stale: int
    overflow: int
    def __init__(self, accepted: _Optional[int] = ..., stale: _Optional[int] = ..., overflow: _Optional[int] = ...) -> None: ...

class ActorWeights(_message.Message):
    __slots__ = ("policy_id", "head", "arrays")
    class ArraysEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: Tensor
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[Tensor, _Mapping]] = ...) -> None: ...
    POLICY_ID_FIELD_NUMBER: _ClassVar[int]
    HEAD_FIELD_NUMBER: _ClassVar[int]
    ARRAYS_FIELD_NUMBER: _ClassVar[int]
    policy_id: str
    head: str
    arrays: _containers.MessageMap[str, Tensor]
    def __init__(self, policy_id: _Optional[str] = ..., head: _Optional[str] = ..., arrays: _Optional[_Mapping[str, Tensor]] = ...) -> None: ...

class Weights(_message.Message):
    __slots__ = ("version", "actors", "done", "buffer_full", "plan", "credit")
    VERSION_FIELD_NUMBER: _ClassVar[int]
    ACTORS_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    BUFFER_FULL_FIELD_NUMBER: _ClassVar[int]
    PLAN_FIELD_NUMBER: _ClassVar[int]
    CREDIT_FIELD_NUMBER: _ClassVar[int]
    version: int
    actors: _containers.RepeatedCompositeFieldContainer[ActorWeights]
    done: bool
    buffer_full: bool
    plan: _containers.RepeatedCompositeFieldContainer[Seats]
    credit: Credit
    def __init__(self, version: _Optional[int] = ..., actors: _Optional[_Iterable[_Union[ActorWeights, _Mapping]]] = ..., done: _Optional[bool] = ..., buffer_full: _Optional[bool] = ..., plan: _Optional[_Iterable[_Union[Seats, _Mapping]]] = ..., credit: _Optional[_Union[Credit, _Mapping]] = ...) -> None: ...

class Credit(_message.Message):
    __slots__ = ("until",)
    UNTIL_FIELD_NUMBER: _ClassVar[int]
    until: int
    def __init__(self, until: _Optional[int] = ...) -> None: ...

class Seats(_message.Message):
    __slots__ = ("seats",)
    class SeatsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: str
        def __init__(self, key: _Optional[str] = ..., value: _Optional[str] = ...) -> None: ...
    SEATS_FIELD_NUMBER: _ClassVar[int]
    seats: _containers.ScalarMap[str, str]
    def __init__(self, seats: _Optional[_Mapping[str, str]] = ...) -> None: ...

class WeightsRequest(_message.Message):
    __slots__ = ("worker_id", "have_version", "credits")
    WORKER_ID_FIELD_NUMBER: _ClassVar[int]
    HAVE_VERSION_FIELD_NUMBER: _ClassVar[int]
    CREDITS_FIELD_NUMBER: _ClassVar[int]
    worker_id: str
    have_version: int
    credits: bool
    def __init__(self, worker_id: _Optional[str] = ..., have_version: _Optional[int] = ..., credits: _Optional[bool] = ...) -> None: ...

class StatusRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class WorkerStatus(_message.Message):
    __slots__ = ("worker_id", "episodes", "next_episode_index", "restarts", "last_seen_seconds_ago", "failed", "removed", "credit", "credit_waits", "credit_wait_seconds")
    WORKER_ID_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    NEXT_EPISODE_INDEX_FIELD_NUMBER: _ClassVar[int]
    RESTARTS_FIELD_NUMBER: _ClassVar[int]
    LAST_SEEN_SECONDS_AGO_FIELD_NUMBER: _ClassVar[int]
    FAILED_FIELD_NUMBER: _ClassVar[int]
    REMOVED_FIELD_NUMBER: _ClassVar[int]
    CREDIT_FIELD_NUMBER: _ClassVar[int]
    CREDIT_WAITS_FIELD_NUMBER: _ClassVar[int]
    CREDIT_WAIT_SECONDS_FIELD_NUMBER: _ClassVar[int]
    worker_id: str
    episodes: int
    next_episode_index: int
    restarts: int
    last_seen_seconds_ago: float
    failed: str
    removed: bool
    credit: int
    credit_waits: int
    credit_wait_seconds: float
    def __init__(self, worker_id: _Optional[str] = ..., episodes: _Optional[int] = ..., next_episode_index: _Optional[int] = ..., restarts: _Optional[int] = ..., last_seen_seconds_ago: _Optional[float] = ..., failed: _Optional[str] = ..., removed: _Optional[bool] = ..., credit: _Optional[int] = ..., credit_waits: _Optional[int] = ..., credit_wait_seconds: _Optional[float] = ...) -> None: ...

class RemovedWorker(_message.Message):
    __slots__ = ("worker_id", "last_episode", "episodes", "pushed", "abandoned")
    WORKER_ID_FIELD_NUMBER: _ClassVar[int]
    LAST_EPISODE_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    PUSHED_FIELD_NUMBER: _ClassVar[int]
    ABANDONED_FIELD_NUMBER: _ClassVar[int]
    worker_id: str
    last_episode: str
    episodes: int
    pushed: int
    abandoned: int
    def __init__(self, worker_id: _Optional[str] = ..., last_episode: _Optional[str] = ..., episodes: _Optional[int] = ..., pushed: _Optional[int] = ..., abandoned: _Optional[int] = ...) -> None: ...

class Placement(_message.Message):
    __slots__ = ("node_id", "hostname", "pid")
    NODE_ID_FIELD_NUMBER: _ClassVar[int]
    HOSTNAME_FIELD_NUMBER: _ClassVar[int]
    PID_FIELD_NUMBER: _ClassVar[int]
    node_id: str
    hostname: str
    pid: int
    def __init__(self, node_id: _Optional[str] = ..., hostname: _Optional[str] = ..., pid: _Optional[int] = ...) -> None: ...

class Status(_message.Message):
    __slots__ = ("version", "env_steps", "trained_env_steps", "budget", "episodes_received", "episodes_trained", "episodes_stale", "episodes_rejected", "episodes_buffered", "episodes_lost", "rejected_by_reason", "steps_per_second", "workers", "done", "run_dir", "policy_return", "policy_success", "mean_policy_lag", "target_scenes", "episodes_abandoned", "removed", "placement", "episodes_duplicate", "episodes_overflow", "ratings", "credits", "env_steps_stale", "env_steps_overflow", "episodes_training")
    class RejectedByReasonEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    class PolicyReturnEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    class PolicySuccessEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    class PlacementEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: Placement
        def __init__(self, key: _Optional[str] = ..., value: _Optional[_Union[Placement, _Mapping]] = ...) -> None: ...
    class RatingsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    VERSION_FIELD_NUMBER: _ClassVar[int]
    ENV_STEPS_FIELD_NUMBER: _ClassVar[int]
    TRAINED_ENV_STEPS_FIELD_NUMBER: _ClassVar[int]
    BUDGET_FIELD_NUMBER: _ClassVar[int]
    EPISODES_RECEIVED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_TRAINED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_STALE_FIELD_NUMBER: _ClassVar[int]
    EPISODES_REJECTED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_BUFFERED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_LOST_FIELD_NUMBER: _ClassVar[int]
    REJECTED_BY_REASON_FIELD_NUMBER: _ClassVar[int]
    STEPS_PER_SECOND_FIELD_NUMBER: _ClassVar[int]
    WORKERS_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    RUN_DIR_FIELD_NUMBER: _ClassVar[int]
    POLICY_RETURN_FIELD_NUMBER: _ClassVar[int]
    POLICY_SUCCESS_FIELD_NUMBER: _ClassVar[int]
    MEAN_POLICY_LAG_FIELD_NUMBER: _ClassVar[int]
    TARGET_SCENES_FIELD_NUMBER: _ClassVar[int]
    EPISODES_ABANDONED_FIELD_NUMBER: _ClassVar[int]
    REMOVED_FIELD_NUMBER: _ClassVar[int]
    PLACEMENT_FIELD_NUMBER: _ClassVar[int]
    EPISODES_DUPLICATE_FIELD_NUMBER: _ClassVar[int]
    EPISODES_OVERFLOW_FIELD_NUMBER: _ClassVar[int]
    RATINGS_FIELD_NUMBER: _ClassVar[int]
    CREDITS_FIELD_NUMBER: _ClassVar[int]
    ENV_STEPS_STALE_FIELD_NUMBER: _ClassVar[int]
    ENV_STEPS_OVERFLOW_FIELD_NUMBER: _ClassVar[int]
    EPISODES_TRAINING_FIELD_NUMBER: _ClassVar[int]
    version: int
    env_steps: int
    trained_env_steps: int
    budget: int
    episodes_received: int
    episodes_trained: int
    episodes_stale: int
    episodes_rejected: int
    episodes_buffered: int
    episodes_lost: int
    rejected_by_reason: _containers.ScalarMap[str, int]
    steps_per_second: float
    workers: _containers.RepeatedCompositeFieldContainer[WorkerStatus]
    done: bool
    run_dir: str
    policy_return: _containers.ScalarMap[str, float]
    policy_success: _containers.ScalarMap[str, float]
    mean_policy_lag: float
    target_scenes: int
    episodes_abandoned: int
    removed: _containers.RepeatedCompositeFieldContainer[RemovedWorker]
    placement: _containers.MessageMap[str, Placement]
    episodes_duplicate: int
    episodes_overflow: int
    ratings: _containers.ScalarMap[str, float]
    credits: Credits
    env_steps_stale: int
    env_steps_overflow: int
    episodes_training: int
    def __init__(self, version: _Optional[int] = ..., env_steps: _Optional[int] = ..., trained_env_steps: _Optional[int] = ..., budget: _Optional[int] = ..., episodes_received: _Optional[int] = ..., episodes_trained: _Optional[int] = ..., episodes_stale: _Optional[int] = ..., episodes_rejected: _Optional[int] = ..., episodes_buffered: _Optional[int] = ..., episodes_lost: _Optional[int] = ..., rejected_by_reason: _Optional[_Mapping[str, int]] = ..., steps_per_second: _Optional[float] = ..., workers: _Optional[_Iterable[_Union[WorkerStatus, _Mapping]]] = ..., done: _Optional[bool] = ..., run_dir: _Optional[str] = ..., policy_return: _Optional[_Mapping[str, float]] = ..., policy_success: _Optional[_Mapping[str, float]] = ..., mean_policy_lag: _Optional[float] = ..., target_scenes: _Optional[int] = ..., episodes_abandoned: _Optional[int] = ..., removed: _Optional[_Iterable[_Union[RemovedWorker, _Mapping]]] = ..., placement: _Optional[_Mapping[str, Placement]] = ..., episodes_duplicate: _Optional[int] = ..., episodes_overflow: _Optional[int] = ..., ratings: _Optional[_Mapping[str, float]] = ..., credits: _Optional[_Union[Credits, _Mapping]] = ..., env_steps_stale: _Optional[int] = ..., env_steps_overflow: _Optional[int] = ..., episodes_training: _Optional[int] = ...) -> None: ...

class Credits(_message.Message):
    __slots__ = ("streams", "outstanding", "waiting", "reserve_steps", "granted", "waits", "wait_seconds", "episodes_promised", "episodes_unpromised")
    STREAMS_FIELD_NUMBER: _ClassVar[int]
    OUTSTANDING_FIELD_NUMBER: _ClassVar[int]
    WAITING_FIELD_NUMBER: _ClassVar[int]
    RESERVE_STEPS_FIELD_NUMBER: _ClassVar[int]
    GRANTED_FIELD_NUMBER: _ClassVar[int]
    WAITS_FIELD_NUMBER: _ClassVar[int]
    WAIT_SECONDS_FIELD_NUMBER: _ClassVar[int]
    EPISODES_PROMISED_FIELD_NUMBER: _ClassVar[int]
    EPISODES_UNPROMISED_FIELD_NUMBER: _ClassVar[int]
    streams: int
    outstanding: int
    waiting: int
    reserve_steps: int
    granted: int
    waits: int
    wait_seconds: float
    episodes_promised: int
    episodes_unpromised: int
    def __init__(self, streams: _Optional[int] = ..., outstanding: _Optional[int] = ..., waiting: _Optional[int] = ..., reserve_steps: _Optional[int] = ..., granted: _Optional[int] = ..., waits: _Optional[int] = ..., wait_seconds: _Optional[float] = ..., episodes_promised: _Optional[int] = ..., episodes_unpromised: _Optional[int] = ...) -> None: ...

class ScaleRequest(_message.Message):
    __slots__ = ("scenes",)
    SCENES_FIELD_NUMBER: _ClassVar[int]
    scenes: int
    def __init__(self, scenes: _Optional[int] = ...) -> None: ...

class ScaleReply(_message.Message):
    __slots__ = ("target_scenes",)
    TARGET_SCENES_FIELD_NUMBER: _ClassVar[int]
    target_scenes: int
    def __init__(self, target_scenes: _Optional[int] = ...) -> None: ...

class CheckpointRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class CheckpointReply(_message.Message):
    __slots__ = ("path", "version")
    PATH_FIELD_NUMBER: _ClassVar[int]
    VERSION_FIELD_NUMBER: _ClassVar[int]
    path: str
    version: int
    def __init__(self, path: _Optional[str] = ..., version: _Optional[int] = ...) -> None: ...
