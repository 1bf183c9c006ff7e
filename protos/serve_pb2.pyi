from protos import mpo_pb2 as _mpo_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ActRequest(_message.Message):
    __slots__ = ("policy", "obs")
    POLICY_FIELD_NUMBER: _ClassVar[int]
    OBS_FIELD_NUMBER: _ClassVar[int]
    policy: str
    obs: _mpo_pb2.Tensor
    def __init__(self, policy: _Optional[str] = ..., obs: _Optional[_Union[_mpo_pb2.Tensor, _Mapping]] = ...) -> None: ...

class ActReply(_message.Message):
    __slots__ = ("policy_id", "weights_version", "action", "dist")
    POLICY_ID_FIELD_NUMBER: _ClassVar[int]
    WEIGHTS_VERSION_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    DIST_FIELD_NUMBER: _ClassVar[int]
    policy_id: str
    weights_version: int
    action: _mpo_pb2.Tensor
    dist: _mpo_pb2.Tensor
    def __init__(self, policy_id: _Optional[str] = ..., weights_version: _Optional[int] = ..., action: _Optional[_Union[_mpo_pb2.Tensor, _Mapping]] = ..., dist: _Optional[_Union[_mpo_pb2.Tensor, _Mapping]] = ...) -> None: ...

class ListPoliciesRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class PolicyInfo(_message.Message):
    __slots__ = ("policy_id", "kind", "metadata_json")
    POLICY_ID_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    METADATA_JSON_FIELD_NUMBER: _ClassVar[int]
    policy_id: str
    kind: str
    metadata_json: str
    def __init__(self, policy_id: _Optional[str] = ..., kind: _Optional[str] = ..., metadata_json: _Optional[str] = ...) -> None: ...

class PolicyList(_message.Message):
    __slots__ = ("policies",)
    POLICIES_FIELD_NUMBER: _ClassVar[int]
    policies: _containers.RepeatedCompositeFieldContainer[PolicyInfo]
    def __init__(self, policies: _Optional[_Iterable[_Union[PolicyInfo, _Mapping]]] = ...) -> None: ...
