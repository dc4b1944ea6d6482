# The replay server: one pod (its buffer is in memory) behind a Service.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: desac-replay
  labels: {app: desac, role: replay}
spec:
  replicas: 1
  selector:
    matchLabels: {app: desac, role: replay}
  template:
    metadata:
      labels: {app: desac, role: replay}
    spec:
      containers:
        - name: replay
          image: desac:latest
          args: ["replay", "--listen", "0.0.0.0:50051", "--preset", "fast"]
          ports:
            - {name: grpc, containerPort: 50051}
          readinessProbe:
            grpc: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests: {cpu: "1", memory: 1Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: desac-replay
spec:
  selector: {app: desac, role: replay}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
