# Prometheus Operator: scrape the metrics export port (8080, the `metrics` container port) of
# every pod of the RayCluster `mpo`, head and scene workers; the learner's `ray_mpo_*` series
# come from the head's. Ray 2.61 wants the cluster's auth token on the metrics endpoint too:
# the Secret the KubeRay operator made for the cluster (named after it; key `auth_token`;
# `kubectl get secrets` shows it). Apply it in the RayCluster's namespace.
apiVersion: monitoring.coreos.com/v1
kind: PodMonitor
metadata:
  name: mpo
  labels:
    app.kubernetes.io/name: mpo
spec:
  selector:
    matchLabels:
      ray.io/cluster: mpo
  podMetricsEndpoints:
    - port: metrics
      path: /metrics
      interval: 15s
      authorization:
        type: Bearer
        credentials:
          name: mpo
          key: auth_token
