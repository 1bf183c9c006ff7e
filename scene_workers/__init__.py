"""Scene workers: one scene each, acting with the newest actors and streaming
finished episodes to the learner. ``runner`` is the plain-Python core (no Ray,
no gRPC) that the serial trainer uses too."""
