# A seg2reg batch job on a KubeRay cluster (the KubeRay operator installed): a RayJob whose
# entrypoint joins the cluster it creates (--address auto) and writes the Parquet table to a
# volume every pod mounts at /data. See docs/scale-out.md.
apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: seg2reg-batch
spec:
  entrypoint: seg2reg batch /data/panoramas --out /data/layouts --engine ray --address auto --no-progress
  shutdownAfterJobFinishes: true
  rayClusterSpec:
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"   # the head schedules; the workers compute
      template:
        spec:
          containers:
            - name: ray-head
              image: seg2reg-ray:0.1.0   # the Dockerfile's image with pip install 'seg2reg[ray]'
              resources:
                requests: {cpu: "1", memory: 2Gi}
              volumeMounts:
                - {name: data, mountPath: /data}
          volumes:
            - name: data
              persistentVolumeClaim: {claimName: seg2reg-data}
    workerGroupSpecs:
      - groupName: cpu
        replicas: 4
        minReplicas: 1
        maxReplicas: 16
        rayStartParams: {}
        template:
          spec:
            containers:
              - name: ray-worker
                image: seg2reg-ray:0.1.0
                resources:
                  requests: {cpu: "8", memory: 8Gi}
                  limits: {cpu: "8", memory: 8Gi}
                volumeMounts:
                  - {name: data, mountPath: /data}
            volumes:
              - name: data
                persistentVolumeClaim: {claimName: seg2reg-data}
