# The actors: scale with `kubectl scale deployment/desac-actor --replicas=M`.
# Each pod takes its id (and so its env and policy streams) from its hostname.
# Actors serve no port; they reconnect with backoff while the servers start.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: desac-actor
  labels: {app: desac, role: actor}
spec:
  replicas: 4
  selector:
    matchLabels: {app: desac, role: actor}
  template:
    metadata:
      labels: {app: desac, role: actor}
    spec:
      containers:
        - name: actor
          image: desac:latest
          args: ["actor", "--replay", "desac-replay:50051", "--learner", "desac-learner:50052",
                 "--id-from-hostname", "--envs", "16"]
          resources:
            requests: {cpu: "1", memory: 512Mi}
