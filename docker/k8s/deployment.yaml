# radalign-server: stateless, so replicas are interchangeable and the HPA may add or remove any.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: radalign
  labels:
    app.kubernetes.io/name: radalign
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: radalign
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: radalign
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      # Above preStop (5 s) + the drain deadline (RADALIGN_DRAIN_TIMEOUT_S, 20 s; the server exits
      # within it) + a margin, so the kubelet's SIGKILL never cuts a drain short.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: radalign-server
          image: localhost/radalign-server:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: RADALIGN_GRPC_LISTEN
              value: "0.0.0.0:50051"
            - name: RADALIGN_HTTP_LISTEN
              value: "0.0.0.0:8080"
            # Long enough for a large Monte Carlo; the image's own default (8 s) suits `docker stop`.
            - name: RADALIGN_DRAIN_TIMEOUT_S
              value: "20"
            # Compute threads = the CPU limit; by default the server counts the node's cores.
            - name: RADALIGN_WORKERS
              valueFrom:
                resourceFieldRef:
                  resource: limits.cpu
                  divisor: "1"
          ports:
            - name: grpc
              containerPort: 50051
            - name: http
              containerPort: 8080
          # Native gRPC probes (grpc.health.v1.Health, service ""). On SIGTERM the server reports
          # NOT_SERVING, so readiness drops at once while it drains.
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 5
            periodSeconds: 10
            timeoutSeconds: 2
            failureThreshold: 3
          lifecycle:
            # Endpoint and DNS removal race the SIGTERM: keep serving while they propagate.
            preStop:
              exec:
                command: ["sleep", "5"]
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
