"""The learner service: the core that buffers, validates and trains, the gRPC server, the
Ray actor that hosts them, Ray metrics, the run directory and the autoscaling rule."""
