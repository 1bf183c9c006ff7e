"""What scenes and learner share: trajectory columns and types, the numpy actor, the policy
mapping, the problem and run config, the scene runner, the wire codec and the gRPC client.
Imports neither ``learner``'s other packages nor ``scene_workers``."""
