"""The math of training: networks, GAE, the PPO loss, PPO, the effective-trajectory
selector, MADDPG and the self-play league. Plain torch and numpy: no Ray, no gRPC."""
