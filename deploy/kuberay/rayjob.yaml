# rgs-batch on a programme's own Kubernetes cluster with KubeRay (https://docs.ray.io/en/latest/cluster/kubernetes/).
# Documented, not run here: see README "Re-analysing survey archives on Ray".
#
#   kubectl apply -f deploy/kuberay/rayjob.yaml
#   kubectl logs -f job/rgs-batch-reanalysis   # progress: surveys done, frames/s
#
# The image is deploy/kuberay/Dockerfile (Ray with the rgs package installed). The profile
# and the model and plugins it pins come from the `rgs-profiles` ConfigMap / volume; every
# node writes survey logs under /results, so /results is a ReadWriteMany volume that all
# pods mount. Frames are read from object storage (s3:// or gs://) with the pods'
# credentials (an IAM role or workload identity for the service account).
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: rgs-batch-reanalysis
spec:
  entrypoint: >-
    rgs-batch /profiles/spatial-aggregation.yaml s3://reef-archive/manifests/2026-season.parquet
    --out /results/2026-season-effnet-a0.4 --batch-size 8
  # rgs-batch joins the cluster through RAY_ADDRESS, which the RayJob sets.
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 3600
  submissionMode: K8sJobMode
  rayClusterSpec:
    rayVersion: "2.60.0"
    headGroupSpec:
      rayStartParams:
        num-cpus: "0" # the head schedules; analysis actors run on the workers
      template:
        spec:
          serviceAccountName: rgs-batch
          containers:
            - name: ray-head
              image: registry.example.invalid/reef/rgs-batch:0.1.0
              resources:
                limits: { cpu: "2", memory: 8Gi }
              volumeMounts:
                - { name: profiles, mountPath: /profiles, readOnly: true }
                - { name: results, mountPath: /results }
          volumes:
            - name: profiles
              persistentVolumeClaim: { claimName: rgs-profiles, readOnly: true }
            - name: results
              persistentVolumeClaim: { claimName: rgs-results }
    workerGroupSpecs:
      # CPU workers: one analysis actor per CPU pair (rgs-batch --actors defaults to half the
      # cluster's CPUs). For a profile whose execution_providers ask for CUDA or TensorRT,
      # use a GPU group instead: rgs-batch then asks one GPU per actor.
      - groupName: cpu
        replicas: 8
        minReplicas: 1
        maxReplicas: 32
        rayStartParams: {}
        template:
          spec:
            serviceAccountName: rgs-batch
            containers:
              - name: ray-worker
                image: registry.example.invalid/reef/rgs-batch:0.1.0
                resources:
                  limits: { cpu: "8", memory: 16Gi }
                volumeMounts:
                  - { name: profiles, mountPath: /profiles, readOnly: true }
                  - { name: results, mountPath: /results }
            volumes:
              - name: profiles
                persistentVolumeClaim: { claimName: rgs-profiles, readOnly: true }
              - name: results
                persistentVolumeClaim: { claimName: rgs-results }
