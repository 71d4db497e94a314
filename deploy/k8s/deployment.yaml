# seg2reg REST service: replicas behind a Service, each taken into rotation only once /readyz
# answers 200 (its model loaded and its warm-up inference passed). See docs/scale-out.md.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: seg2reg
  labels:
    app.kubernetes.io/name: seg2reg
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: seg2reg
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0   # a new replica must be ready before an old one goes
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: seg2reg
    spec:
      terminationGracePeriodSeconds: 30   # > preStop's 5 s + SEG2REG_SHUTDOWN_TIMEOUT_S (20 s)
      containers:
        - name: seg2reg
          image: seg2reg:0.1.0   # built from the repository's Dockerfile
          ports:
            - name: http
              containerPort: 8000
          env:
            # One inference per core of the CPU request: the service's own admission control
            # then answers 503 "overloaded" (with Retry-After) instead of queueing without bound.
            - name: SEG2REG_MAX_CONCURRENT
              value: "2"
            - name: SEG2REG_INTRA_OP_THREADS
              value: "1"
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              cpu: "2"
              memory: 3Gi
          readinessProbe:          # in the Service's endpoints only while ready
            httpGet:
              path: /readyz
              port: http
            initialDelaySeconds: 5
            periodSeconds: 5
            timeoutSeconds: 4
            failureThreshold: 2
          lifecycle:
            preStop:               # leave the Service's endpoints before uvicorn stops listening
              exec:
                command: ["sleep", "5"]
          livenessProbe:           # restarted only when the process itself stops answering
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 30
            periodSeconds: 10
            timeoutSeconds: 4
            failureThreshold: 3
---
apiVersion: v1
kind: Service
metadata:
  name: seg2reg
  labels:
    app.kubernetes.io/name: seg2reg
spec:
  selector:
    app.kubernetes.io/name: seg2reg
  ports:
    - name: http
      port: 80
      targetPort: http
