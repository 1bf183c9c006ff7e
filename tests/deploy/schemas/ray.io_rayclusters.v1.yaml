# The openAPIV3Schema of the KubeRay RayCluster CRD, version ray.io/v1, vendored for
# tests/deploy/test_deploy_files.py (the tests run without network and without a cluster).
#
# Source: https://github.com/ray-project/kuberay
#   file   helm-chart/kuberay-operator/crds/ray.io_rayclusters.yaml
#   commit 017710c025a86af5225c0e68cd78fb06e2918296 (controller-gen v0.16.5; a KubeRay with
#          spec.authOptions, i.e. v1.5.1 or newer)
#   path   spec.versions[name=v1].schema.openAPIV3Schema
#
# Copied as it is there, except for trimming: the full schema is about 450 kB, almost all of
# it the Kubernetes PodSpec, Service and status types, repeated. Each subtree marked
# `x-trimmed: true` stands for one that was cut; it keeps its type and, where the original has
# them, its required keys, and accepts any content (x-kubernetes-preserve-unknown-fields).
# Kept whole: every Ray-specific field of spec (head group, worker groups, auth, autoscaler
# scalars), a pod template's metadata, and of a container: name, image, env, ports,
# resources, volumeMounts and the scalar fields. The rest of the PodSpec (affinity,
# tolerations, ...) and of a volume (emptyDir, persistentVolumeClaim, ...) is trimmed.
# `&name` / `*name` are YAML anchors for the parts the CRD repeats word for word.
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
        authOptions:
          properties:
            enableK8sTokenAuth:
              type: boolean
            mode:
              enum:
                - disabled
                - token
              type: string
          type: object
        autoscalerOptions:
          properties:
            env:
              type: array
              x-trimmed: true
            envFrom:
              type: array
              x-trimmed: true
            idleTimeoutSeconds:
              format: int32
              type: integer
            image:
              type: string
            imagePullPolicy:
              type: string
            resources:
              type: object
              x-kubernetes-preserve-unknown-fields: true
              x-trimmed: true
            securityContext:
              type: object
              x-kubernetes-preserve-unknown-fields: true
              x-trimmed: true
            upscalingMode:
              enum:
                - Default
                - Aggressive
                - Conservative
              type: string
            version:
              enum:
                - v1
                - v2
              type: string
            volumeMounts:
              type: array
              x-trimmed: true
          type: object
        enableInTreeAutoscaling:
          type: boolean
        gcsFaultToleranceOptions:
          required:
            - redisAddress
          type: object
          x-kubernetes-preserve-unknown-fields: true
          x-trimmed: true
        headGroupSpec:
          properties:
            enableIngress:
              type: boolean
            headService:
              type: object
              x-kubernetes-preserve-unknown-fields: true
              x-trimmed: true
            labels: &string_map
              additionalProperties:
                type: string
              type: object
            rayStartParams: *string_map
            resources: *string_map
            serviceType:
              type: string
            template: &pod_template
              properties:
                metadata:
                  properties:
                    annotations: *string_map
                    finalizers:
                      items:
                        type: string
                      type: array
                    labels: *string_map
                    name:
                      type: string
                    namespace:
                      type: string
                  type: object
                spec:
                  properties:
                    containers:
                      items:
                        properties:
                          args: &string_list
                            items:
                              type: string
                            type: array
                            x-kubernetes-list-type: atomic
                          command: *string_list
                          env:
                            items:
                              properties:
                                name:
                                  type: string
                                value:
                                  type: string
                                valueFrom:
                                  type: object
                                  x-kubernetes-preserve-unknown-fields: true
                                  x-trimmed: true
                              required:
                                - name
                              type: object
                            type: array
                            x-kubernetes-list-map-keys:
                              - name
                            x-kubernetes-list-type: map
                          envFrom:
                            type: array
                            x-trimmed: true
                          image:
                            type: string
                          imagePullPolicy:
                            type: string
                          lifecycle: &trimmed_object
                            type: object
                            x-kubernetes-preserve-unknown-fields: true
                            x-trimmed: true
                          livenessProbe: *trimmed_object
                          name:
                            type: string
                          ports:
                            items:
                              properties:
                                containerPort:
                                  format: int32
                                  type: integer
                                hostIP:
                                  type: string
                                hostPort:
                                  format: int32
                                  type: integer
                                name:
                                  type: string
                                protocol:
                                  default: TCP
                                  type: string
                              required:
                                - containerPort
                              type: object
                            type: array
                            x-kubernetes-list-map-keys:
                              - containerPort
                              - protocol
                            x-kubernetes-list-type: map
                          readinessProbe: *trimmed_object
                          resizePolicy:
                            type: array
                            x-trimmed: true
                          resources:
                            properties:
                              claims:
                                items:
                                  properties:
                                    name:
                                      type: string
                                    request:
                                      type: string
                                  required:
                                    - name
                                  type: object
                                type: array
                                x-kubernetes-list-map-keys:
                                  - name
                                x-kubernetes-list-type: map
                              limits:
                                additionalProperties: &quantity
                                  anyOf:
                                    - type: integer
                                    - type: string
                                  pattern: '^(\+|-)?(([0-9]+(\.[0-9]*)?)|(\.[0-9]+))(([KMGTPE]i)|[numkMGTPE]|([eE](\+|-)?(([0-9]+(\.[0-9]*)?)|(\.[0-9]+))))?$'
                                  x-kubernetes-int-or-string: true
                                type: object
                              requests:
                                additionalProperties: *quantity
                                type: object
                            type: object
                          restartPolicy:
                            type: string
                          restartPolicyRules:
                            type: array
                            x-trimmed: true
                          securityContext: *trimmed_object
                          startupProbe: *trimmed_object
                          stdin:
                            type: boolean
                          stdinOnce:
                            type: boolean
                          terminationMessagePath:
                            type: string
                          terminationMessagePolicy:
                            type: string
                          tty:
                            type: boolean
                          volumeDevices:
                            type: array
                            x-trimmed: true
                          volumeMounts:
                            items:
                              properties:
                                mountPath:
                                  type: string
                                mountPropagation:
                                  type: string
                                name:
                                  type: string
                                readOnly:
                                  type: boolean
                                recursiveReadOnly:
                                  type: string
                                subPath:
                                  type: string
                                subPathExpr:
                                  type: string
                              required:
                                - mountPath
                                - name
                              type: object
                            type: array
                            x-kubernetes-list-map-keys:
                              - mountPath
                            x-kubernetes-list-type: map
                          workingDir:
                            type: string
                        required:
                          - name
                        type: object
                      type: array
                      x-kubernetes-list-map-keys:
                        - name
                      x-kubernetes-list-type: map
                    volumes:
                      items:
                        properties:
                          name:
                            type: string
                        required:
                          - name
                        type: object
                        x-kubernetes-preserve-unknown-fields: true
                        x-trimmed: true
                      type: array
                      x-kubernetes-list-map-keys:
                        - name
                      x-kubernetes-list-type: map
                  required:
                    - containers
                  type: object
                  x-kubernetes-preserve-unknown-fields: true
                  x-trimmed: true
              type: object
          required:
            - template
          type: object
        headServiceAnnotations: *string_map
        managedBy:
          type: string
          x-kubernetes-validations:
            - message: the managedBy field is immutable
              rule: self == oldSelf
            - message: the managedBy field value must be either 'ray.io/kuberay-operator'
                or 'kueue.x-k8s.io/multikueue'
              rule: self in ['ray.io/kuberay-operator', 'kueue.x-k8s.io/multikueue']
        rayVersion:
          type: string
        suspend:
          type: boolean
        ttlSecondsAfterIdle:
          format: int32
          minimum: 0
          type: integer
        upgradeStrategy:
          properties:
            type:
              enum:
                - Recreate
                - None
              type: string
          type: object
        workerGroupSpecs:
          items:
            properties:
              groupName:
                type: string
              idleTimeoutSeconds:
                format: int32
                type: integer
              labels: *string_map
              maxReplicas:
                default: 2147483647
                format: int32
                type: integer
              minReplicas:
                default: 0
                format: int32
                type: integer
              numOfHosts:
                default: 1
                format: int32
                type: integer
              rayStartParams: *string_map
              replicas:
                default: 0
                format: int32
                type: integer
              resources: *string_map
              scaleStrategy:
                properties:
                  workersToDelete:
                    items:
                      type: string
                    type: array
                type: object
              suspend:
                type: boolean
              template: *pod_template
            required:
              - groupName
              - maxReplicas
              - minReplicas
              - template
            type: object
          type: array
      required:
        - headGroupSpec
      type: object
    status:
      type: object
      x-kubernetes-preserve-unknown-fields: true
      x-trimmed: true
  type: object
