# TrainConfig settings for a run whose scene workers sit on other machines than the learner
# (deploy/cluster.yaml, deploy/cluster-onprem.yaml, deploy/kuberay/): pass it with
# `mpo train --config deploy/cluster_train.yaml`; flags and other settings stay as they are.
runtime:
  # The learner's gRPC server binds to every interface, so that workers on other nodes reach
  # it (the default, 127.0.0.1, serves only its own node). Every call still needs the run's
  # token; set tls_cert/tls_key for TLS on a network you do not trust.
  host: 0.0.0.0
  # A fixed port, so a firewall or a Kubernetes NetworkPolicy can let the workers in.
  port: 50051
