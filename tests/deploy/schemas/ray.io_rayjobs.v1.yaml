# The openAPIV3Schema of the KubeRay RayJob CRD, version ray.io/v1, vendored for
# tests/deploy/test_deploy_files.py (the tests run without network and without a cluster).
#
# Source: https://github.com/ray-project/kuberay
#   file   helm-chart/kuberay-operator/crds/ray.io_rayjobs.yaml
#   commit 037e91b0e311e6240431a4dcb111fab341a6f613 (controller-gen v0.15.0)
#   path   spec.versions[name=v1].schema.openAPIV3Schema
#
# Copied as it is there, except for trimming: the full file is about 1.2 MB, almost all of it
# spec.rayClusterSpec (the RayCluster spec again; its own schema is
# ray.io_rayclusters.v1.yaml) and spec.submitterPodTemplate (a Kubernetes PodTemplateSpec).
# Those two and status are marked `x-trimmed: true`: they keep their type and accept any
# content (x-kubernetes-preserve-unknown-fields). Every other field of spec is kept whole.
# The RayJob in deploy/kuberay/ uses clusterSelector, so it has neither trimmed field.
openAPIV3Schema:
  properties:
    apiVersion:
      type: string
    kind:
      type: string
    metadata:
      type: object
    spec:
      properties:
        activeDeadlineSeconds:
          format: int32
          type: integer
        backoffLimit:
          default: 0
          format: int32
          type: integer
        clusterSelector:
          additionalProperties:
            type: string
          type: object
        entrypoint:
          type: string
        entrypointNumCpus:
          type: number
        entrypointNumGpus:
          type: number
        entrypointResources:
          type: string
        jobId:
          type: string
        metadata:
          additionalProperties:
            type: string
          type: object
        rayClusterSpec:
          required:
            - headGroupSpec
          type: object
          x-kubernetes-preserve-unknown-fields: true
          x-trimmed: true
        runtimeEnvYAML:
          type: string
        shutdownAfterJobFinishes:
          type: boolean
        submissionMode:
          default: K8sJobMode
          type: string
        submitterConfig:
          properties:
            backoffLimit:
              format: int32
              type: integer
          type: object
        submitterPodTemplate:
          type: object
          x-kubernetes-preserve-unknown-fields: true
          x-trimmed: true
        suspend:
          type: boolean
        ttlSecondsAfterFinished:
          default: 0
          format: int32
          type: integer
      required:
        - entrypoint
      type: object
    status:
      type: object
      x-kubernetes-preserve-unknown-fields: true
      x-trimmed: true
  type: object
