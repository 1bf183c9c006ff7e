# The openAPIV3Schema of the KubeRay RayService CRD, version ray.io/v1, vendored for
# tests/deploy/test_deploy_files.py (the tests run without network and without a cluster).
#
# Source: https://github.com/ray-project/kuberay
#   file   helm-chart/kuberay-operator/crds/ray.io_rayservices.yaml
#   commit 97509c3a7216cf3440af381646560a1885afb53b (controller-gen v0.16.5)
#   path   spec.versions[name=v1].schema.openAPIV3Schema
#
# Copied as it is there, except for trimming: the full file is about 1 MB, almost all of it
# spec.rayClusterConfig (the RayCluster spec again: the tests check it against
# ray.io_rayclusters.v1.yaml's spec) and status. Those two are marked `x-trimmed: true`: they
# keep their type and required keys and accept any content (x-kubernetes-preserve-unknown-fields).
# Every other field of spec (serveConfigV2, serveService, upgradeStrategy, ...) is kept whole.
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
        deploymentUnhealthySecondThreshold:
          format: int32
          type: integer
        excludeHeadPodFromServeSvc:
          type: boolean
        managedBy:
          type: string
          x-kubernetes-validations:
          - message: the managedBy field is immutable
            rule: self == oldSelf
          - message: the managedBy field value must be either 'ray.io/kuberay-operator' or 'kueue.x-k8s.io/multikueue'
            rule: self in ['ray.io/kuberay-operator', 'kueue.x-k8s.io/multikueue']
        rayClusterConfig:
          required:
          - headGroupSpec
          type: object
          x-kubernetes-preserve-unknown-fields: true
          x-trimmed: true
        rayClusterDeletionDelaySeconds:
          format: int32
          minimum: 0
          type: integer
        serveConfigV2:
          type: string
        serveService:
          properties:
            apiVersion:
              type: string
            kind:
              type: string
            metadata:
              properties:
                annotations:
                  additionalProperties:
                    type: string
                  type: object
                finalizers:
                  items:
                    type: string
                  type: array
                labels:
                  additionalProperties:
                    type: string
                  type: object
                name:
                  type: string
                namespace:
                  type: string
              type: object
            spec:
              properties:
                allocateLoadBalancerNodePorts:
                  type: boolean
                clusterIP:
                  type: string
                clusterIPs:
                  items:
                    type: string
                  type: array
                  x-kubernetes-list-type: atomic
                externalIPs:
                  items:
                    type: string
                  type: array
                  x-kubernetes-list-type: atomic
                externalName:
                  type: string
                externalTrafficPolicy:
                  type: string
                healthCheckNodePort:
                  format: int32
                  type: integer
                internalTrafficPolicy:
                  type: string
                ipFamilies:
                  items:
                    type: string
                  type: array
                  x-kubernetes-list-type: atomic
                ipFamilyPolicy:
                  type: string
                loadBalancerClass:
                  type: string
                loadBalancerIP:
                  type: string
                loadBalancerSourceRanges:
                  items:
                    type: string
                  type: array
                  x-kubernetes-list-type: atomic
                ports:
                  items:
                    properties:
                      appProtocol:
                        type: string
                      name:
                        type: string
                      nodePort:
                        format: int32
                        type: integer
                      port:
                        format: int32
                        type: integer
                      protocol:
                        default: TCP
                        type: string
                      targetPort:
                        anyOf:
                        - type: integer
                        - type: string
                        x-kubernetes-int-or-string: true
                    required:
                    - port
                    type: object
                  type: array
                  x-kubernetes-list-map-keys:
                  - port
                  - protocol
                  x-kubernetes-list-type: map
                publishNotReadyAddresses:
                  type: boolean
                selector:
                  additionalProperties:
                    type: string
                  type: object
                  x-kubernetes-map-type: atomic
                sessionAffinity:
                  type: string
                sessionAffinityConfig:
                  properties:
                    clientIP:
                      properties:
                        timeoutSeconds:
                          format: int32
                          type: integer
                      type: object
                  type: object
                trafficDistribution:
                  type: string
                type:
                  type: string
              type: object
            status:
              properties:
                conditions:
                  items:
                    properties:
                      lastTransitionTime:
                        format: date-time
                        type: string
                      message:
                        maxLength: 32768
                        type: string
                      observedGeneration:
                        format: int64
                        minimum: 0
                        type: integer
                      reason:
                        maxLength: 1024
                        minLength: 1
                        pattern: ^[A-Za-z]([A-Za-z0-9_,:]*[A-Za-z0-9_])?$
                        type: string
                      status:
                        enum:
                        - 'True'
                        - 'False'
                        - Unknown
                        type: string
                      type:
                        maxLength: 316
                        pattern: ^([a-z0-9]([-a-z0-9]*[a-z0-9])?(\.[a-z0-9]([-a-z0-9]*[a-z0-9])?)*/)?(([A-Za-z0-9][-A-Za-z0-9_.]*)?[A-Za-z0-9])$
                        type: string
                    required:
                    - lastTransitionTime
                    - message
                    - reason
                    - status
                    - type
                    type: object
                  type: array
                  x-kubernetes-list-map-keys:
                  - type
                  x-kubernetes-list-type: map
                loadBalancer:
                  properties:
                    ingress:
                      items:
                        properties:
                          hostname:
                            type: string
                          ip:
                            type: string
                          ipMode:
                            type: string
                          ports:
                            items:
                              properties:
                                error:
                                  maxLength: 316
                                  pattern: ^([a-z0-9]([-a-z0-9]*[a-z0-9])?(\.[a-z0-9]([-a-z0-9]*[a-z0-9])?)*/)?(([A-Za-z0-9][-A-Za-z0-9_.]*)?[A-Za-z0-9])$
                                  type: string
                                port:
                                  format: int32
                                  type: integer
                                protocol:
                                  type: string
                              required:
                              - error
                              - port
                              - protocol
                              type: object
                            type: array
                            x-kubernetes-list-type: atomic
                        type: object
                      type: array
                      x-kubernetes-list-type: atomic
                  type: object
              type: object
          type: object
        serviceUnhealthySecondThreshold:
          format: int32
          type: integer
        suspend:
          type: boolean
        upgradeStrategy:
          properties:
            clusterUpgradeOptions:
              properties:
                gatewayClassName:
                  type: string
                intervalSeconds:
                  format: int32
                  type: integer
                maxSurgePercent:
                  default: 100
                  format: int32
                  type: integer
                stepSizePercent:
                  format: int32
                  type: integer
              required:
              - gatewayClassName
              - intervalSeconds
              - stepSizePercent
              type: object
            type:
              type: string
          type: object
      required:
      - rayClusterConfig
      type: object
    status:
      type: object
      x-kubernetes-preserve-unknown-fields: true
      x-trimmed: true
  type: object
