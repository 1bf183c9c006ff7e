# `mpo serve` on Kubernetes: the exported policies (`mpo export RUN --out DIR`) as a
# RayService (KubeRay operator, ray.io/v1). Serve runs the application of
# learner/serve/app.py: the gRPC front (mpo.v1.Policy/Act with the run's token, and
# grpc.health.v1) on the head pod, port 50061, and the `Policies` replicas (onnxruntime)
# wherever Serve places them, here 1 to 4 by Serve's autoscaling.
#
#   kubectl create secret generic mpo-serve-token --from-file=token=DIR/token
#   kubectl apply -f deploy/kuberay/rayservice.yaml
#   kubectl get rayservice mpo-serve                 # ready once the application is RUNNING
#   kubectl port-forward svc/mpo-serve-head-svc 50061:50061
#   grpc_health_probe -addr=localhost:50061          # SERVING
#
# The export folder must be readable where Serve builds the application: here a
# ReadOnlyMany volume claim, `mpo-policies`, holding DIR at its root, mounted in every pod
# (or copy DIR into the image). The models travel to the replicas as bytes, so only the
# build reads the files. The token comes from the Secret above (MPO_SERVE_TOKEN).
# KubeRay keeps its own probes on the Ray containers: it reaches the head's dashboard
# through the head Service, so the head must not wait for the policies to be ready; a
# gRPC load balancer or a `grpc: {port: 50061}` probe checks grpc.health.v1 (deploy/README.md).
apiVersion: ray.io/v1
kind: RayService
metadata:
  name: mpo-serve
  labels:
    app.kubernetes.io/name: mpo
spec:
  serveConfigV2: |
    applications:
      - name: mpo-policies
        import_path: learner.serve.app:build
        route_prefix: null
        args:
          export_dir: /home/ray/policies
          host: 0.0.0.0
          port: 50061
          autoscaling_config:
            min_replicas: 1
            max_replicas: 4
            target_ongoing_requests: 2
  rayClusterConfig:
    rayVersion: "2.61.0"
    headGroupSpec:
      serviceType: ClusterIP
      rayStartParams:
        dashboard-host: "0.0.0.0"
      template:
        metadata:
          labels:
            app.kubernetes.io/name: mpo
            app.kubernetes.io/component: serve-head
        spec:
          containers:
            - name: ray-head
              image: mpo:0.2.0
              imagePullPolicy: IfNotPresent
              env:
                - name: MPO_SERVE_TOKEN
                  valueFrom:
                    secretKeyRef:
                      name: mpo-serve-token
                      key: token
              ports:
                - containerPort: 6379
                  name: gcs-server
                - containerPort: 8265
                  name: dashboard
                - containerPort: 8000
                  name: serve
                # the gRPC front of learner/serve/front.py
                - containerPort: 50061
                  name: policy-grpc
              resources:
                requests:
                  cpu: "2"
                  memory: 4Gi
                limits:
                  cpu: "2"
                  memory: 4Gi
              volumeMounts:
                - name: policies
                  mountPath: /home/ray/policies
                  readOnly: true
          volumes:
            - name: policies
              persistentVolumeClaim:
                claimName: mpo-policies
                readOnly: true
    workerGroupSpecs:
      - groupName: policies
        replicas: 1
        minReplicas: 1
        maxReplicas: 2
        rayStartParams: {}
        template:
          metadata:
            labels:
              app.kubernetes.io/name: mpo
              app.kubernetes.io/component: serve-policies
          spec:
            containers:
              - name: ray-worker
                image: mpo:0.2.0
                imagePullPolicy: IfNotPresent
                env:
                  - name: MPO_SERVE_TOKEN
                    valueFrom:
                      secretKeyRef:
                        name: mpo-serve-token
                        key: token
                ports:
                  - containerPort: 8000
                    name: serve
                resources:
                  requests:
                    cpu: "2"
                    memory: 2Gi
                  limits:
                    cpu: "2"
                    memory: 2Gi
                volumeMounts:
                  - name: policies
                    mountPath: /home/ray/policies
                    readOnly: true
            volumes:
              - name: policies
                persistentVolumeClaim:
                  claimName: mpo-policies
                  readOnly: true
