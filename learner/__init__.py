"""The learner: MPO's math (networks, GAE, PPO loss, trajectory selector, MADDPG)
and the processes that host it. Nothing under ``learner/`` except the service
and CLI modules imports Ray or gRPC."""
