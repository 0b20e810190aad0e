# HTTP/JSON: an ordinary ClusterIP Service. Each HTTP/1.1 request is short, so kube-proxy's
# per-connection balancing spreads them well enough.
apiVersion: v1
kind: Service
metadata:
  name: radalign-http
  labels:
    app.kubernetes.io/name: radalign
spec:
  selector:
    app.kubernetes.io/name: radalign
  ports:
    - name: http
      port: 8080
      targetPort: http
---
# gRPC: headless, so DNS returns every ready pod's address and a gRPC client balances per request
# itself (dns:///radalign-grpc.NAMESPACE.svc.cluster.local:50051 with the round_robin policy).
# A ClusterIP would pin each long-lived HTTP/2 connection, and all its requests, to one pod.
apiVersion: v1
kind: Service
metadata:
  name: radalign-grpc
  labels:
    app.kubernetes.io/name: radalign
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: radalign
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
