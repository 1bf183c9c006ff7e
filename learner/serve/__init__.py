"""Policies outside the run: ``export`` (a run's actors as ONNX files, built by ``graph``),
``policies`` (onnxruntime sessions and the checks a request must pass), the gRPC ``front``
(``Act``, the token, ``grpc.health.v1``) and the Ray Serve ``app`` of ``mpo serve``."""
