# Scales on CPU: the fit is CPU-bound, and requests are spread evenly only with client-side (or L7)
# balancing, so average utilisation reflects load.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: radalign
  labels:
    app.kubernetes.io/name: radalign
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: radalign
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
