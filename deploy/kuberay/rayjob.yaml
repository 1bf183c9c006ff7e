# `mpo train` as a Ray job on the RayCluster of raycluster.yaml (KubeRay operator, ray.io/v1).
#
#   kubectl apply -f deploy/kuberay/rayjob.yaml
#   kubectl get rayjob mpo-train                      # job status, deployment status
#   kubectl logs -l ray.io/cluster=mpo,ray.io/node-type=head -c ray-head --tail=50
#
# The driver runs on the head pod, where Ray sets RAY_ADDRESS, so `--address auto` joins that
# cluster. --scenes matches the worker group (2 pods x 4 CPUs); the config file (in the image)
# makes the learner's gRPC server listen on all interfaces, port 50051, for the worker pods.
# The run directory is on the head pod's `runs` volume; `mpo status --run` and `mpo scale
# --run` read it there (deploy/README.md).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: mpo-train
  labels:
    app.kubernetes.io/name: mpo
spec:
  # the running cluster of raycluster.yaml, instead of a new one per job
  clusterSelector:
    ray.io/cluster: mpo
  # The operator posts the job to the dashboard itself (with the cluster's auth token), so no
  # submitter pod needs the token.
  submissionMode: HTTPMode
  entrypoint: >-
    mpo train --address auto --env usv --algo mpo --scenes 8 --steps 1000000
    --config /home/ray/mpo/deploy/cluster_train.yaml
    --out /home/ray/runs/usv-mpo-s0 --no-progress
