# Scale the seg2reg Deployment on CPU: an inference keeps its core busy, so CPU utilisation of
# the request is the load. See docs/scale-out.md.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: seg2reg
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: seg2reg
  minReplicas: 2
  maxReplicas: 20
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300   # a replica loads its model before it is ready: do not flap
