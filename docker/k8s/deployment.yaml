# radalign-server: stateless, so replicas are interchangeable and the HPA may add or remove any.
# TLS on both API ports and bearer tokens, from two Secrets mounted read-only (README "Security"):
#   kubectl create secret tls radalign-tls --cert=server.crt --key=server.key
#   kubectl create secret generic radalign-auth-tokens --from-file=tokens=./tokens
# Metrics and probes stay plain HTTP on their own port (8081).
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
        prometheus.io/port: "8081"
        prometheus.io/path: /metrics
    spec:
      # Above preStop (5 s) + the drain deadline (RADALIGN_DRAIN_TIMEOUT_S, 20 s; the server exits
      # within it) + a margin, so the kubelet's SIGKILL never cuts a drain short.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # The Secret files are group 10001 and mode 0440: readable by the server only.
        fsGroup: 10001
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
            - name: RADALIGN_METRICS_LISTEN
              value: "0.0.0.0:8081"
            - name: RADALIGN_TLS_CERT
              value: /etc/radalign/tls/tls.crt
            - name: RADALIGN_TLS_KEY
              value: /etc/radalign/tls/tls.key
            - name: RADALIGN_AUTH_TOKENS_FILE
              value: /etc/radalign/auth/tokens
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
            - name: metrics
              containerPort: 8081
          # The kubelet's gRPC probe cannot speak TLS, so the probes use the plain metrics port:
          # /readyz answers 503 from SIGTERM on, so readiness drops at once while it drains.
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /healthz
              port: metrics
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
          volumeMounts:
            - name: tls
              mountPath: /etc/radalign/tls
              readOnly: true
            - name: auth-tokens
              mountPath: /etc/radalign/auth
              readOnly: true
      volumes:
        # A renewed Secret appears in the files; `kill -HUP 1` in the container (or a restart)
        # makes HTTPS use it, gRPC takes it at the next restart (README "Security").
        - name: tls
          secret:
            secretName: radalign-tls
            defaultMode: 0440
        - name: auth-tokens
          secret:
            secretName: radalign-auth-tokens
            defaultMode: 0440
