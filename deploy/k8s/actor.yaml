# The actors: scale with `kubectl scale statefulset/desac-actor --replicas=M`.
# A StatefulSet, so that pod i is desac-actor-i and takes id i (and with it
# its env and policy streams) from its hostname: replicas never share an id.
# Actors serve only their metrics; they reconnect with backoff while the servers start.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: desac-actor
  labels: {app: desac, role: actor}
spec:
  serviceName: desac-actor
  podManagementPolicy: Parallel  # start and stop replicas together, not one by one
  replicas: 4
  selector:
    matchLabels: {app: desac, role: actor}
  template:
    metadata:
      labels: {app: desac, role: actor}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: actor
          image: desac:latest
          imagePullPolicy: IfNotPresent  # an image loaded into the cluster (README, "On Kubernetes")
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          command: ["/opt/desac/bin/desac-actor"]  # `desac actor` without LibTorch: a ninth of the memory
          args: ["--replay", "desac-replay:50051", "--learner", "desac-learner:50052",
                 "--id-from-hostname", "--envs", "16",
                 "--token-file", "/etc/desac/token", "--tls-ca", "/etc/desac-tls/ca.pem",
                 "--tls-cert", "/etc/desac-tls/cert.pem", "--tls-key", "/etc/desac-tls/key.pem",
                 "--metrics-listen", "0.0.0.0:9100"]
          ports:
            - {name: metrics, containerPort: 9100}
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "1", memory: 1Gi}
          volumeMounts:
            - {name: token, mountPath: /etc/desac, readOnly: true}
            - {name: tls, mountPath: /etc/desac-tls, readOnly: true}
      volumes:
        - name: token
          secret: {secretName: desac-token}
        - name: tls
          secret: {secretName: desac-tls}
---
# The StatefulSet's governing Service (headless; only metrics are served).
apiVersion: v1
kind: Service
metadata:
  name: desac-actor
  labels: {app: desac, role: actor}
spec:
  clusterIP: None
  selector: {app: desac, role: actor}
