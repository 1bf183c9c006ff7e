# A long-running Ray cluster for MPO on Kubernetes (KubeRay operator, ray.io/v1). The head pod
# hosts the learner actor (custom resource `learner`) and the job's driver; the scene workers
# ask for `scenes`, which only the `scenes` worker group has, so they run on worker pods, and
# the in-tree autoscaler adds worker pods (up to maxReplicas) when `mpo scale` asks for more.
#
#   kubectl apply -f deploy/kuberay/raycluster.yaml
#   kubectl apply -f deploy/kuberay/rayjob.yaml        # mpo train on this cluster
#   kubectl apply -f deploy/kuberay/podmonitor.yaml    # Prometheus Operator scraping
#
# The image is deploy/Dockerfile's; push it where the cluster can pull it and put its name in
# every `image:` below (and in rayjob.yaml). deploy/README.md has the walk-through.
apiVersion: ray.io/v1
kind: RayCluster
metadata:
  name: mpo
  labels:
    app.kubernetes.io/name: mpo
spec:
  rayVersion: "2.61.0"
  # Token authentication (KubeRay 1.5.1 or newer): the operator makes a Secret holding a random
  # token, named after this cluster, and sets RAY_AUTH_MODE and RAY_AUTH_TOKEN in every Ray
  # container; the dashboard, the jobs API and the metrics endpoints want that token.
  authOptions:
    mode: token
  enableInTreeAutoscaling: true
  autoscalerOptions:
    upscalingMode: Default
    idleTimeoutSeconds: 300
  headGroupSpec:
    # The head Service (mpo-head-svc) stays inside the cluster: reach the dashboard with
    # `kubectl port-forward svc/mpo-head-svc 8265:8265`. LoadBalancer exposes it outside.
    serviceType: ClusterIP
    rayStartParams:
      dashboard-host: "0.0.0.0"
      metrics-export-port: "8080"
      resources: '"{\"learner\": 1}"'
    template:
      metadata:
        labels:
          app.kubernetes.io/name: mpo
          app.kubernetes.io/component: head
      spec:
        containers:
          - name: ray-head
            image: mpo:0.2.0
            imagePullPolicy: IfNotPresent
            env:
              - name: MUJOCO_GL
                value: egl
            ports:
              - containerPort: 6379
                name: gcs-server
              - containerPort: 8265
                name: dashboard
              - containerPort: 10001
                name: client
              - containerPort: 8080
                name: metrics
              # the learner's gRPC server (deploy/cluster_train.yaml: runtime.port), with the
              # grpc.health.v1 service (no token). No readinessProbe on it: the learner runs
              # only while a job does, and an unready head would keep the cluster from `ready`
              # and the RayJob from being submitted (deploy/README.md, Health checks).
              - containerPort: 50051
                name: learner-grpc
            # A CPU learner. For a GPU learner add `nvidia.com/gpu: 1` to limits, build the
            # image FROM the -gpu Ray image and add `--learner-gpus 1` to the job's entrypoint.
            resources:
              requests:
                cpu: "4"
                memory: 16Gi
              limits:
                cpu: "4"
                memory: 16Gi
            volumeMounts:
              - name: runs
                mountPath: /home/ray/runs
        volumes:
          # Run directories (checkpoints, metrics, the run's token). An emptyDir goes with the
          # pod; use a persistentVolumeClaim to keep them for `mpo train --resume`.
          - name: runs
            emptyDir: {}
  workerGroupSpecs:
    - groupName: scenes
      replicas: 2
      minReplicas: 1
      maxReplicas: 8
      rayStartParams:
        metrics-export-port: "8080"
        # one scene worker per CPU: the same number as the container's cpu limit
        resources: '"{\"scenes\": 4}"'
      template:
        metadata:
          labels:
            app.kubernetes.io/name: mpo
            app.kubernetes.io/component: scenes
        spec:
          containers:
            - name: ray-worker
              image: mpo:0.2.0
              imagePullPolicy: IfNotPresent
              env:
                - name: MUJOCO_GL
                  value: egl
              ports:
                - containerPort: 8080
                  name: metrics
              resources:
                requests:
                  cpu: "4"
                  memory: 8Gi
                limits:
                  cpu: "4"
                  memory: 8Gi
