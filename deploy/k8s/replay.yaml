# The replay server: one pod behind a Service. Its buffer is in memory and
# checkpointed every 30 s (and at SIGTERM) to a PersistentVolumeClaim, so a
# rescheduled pod goes on with its contents; actors resend what it had not
# checkpointed.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: desac-replay
  labels: {app: desac}
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests: {storage: 1Gi}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: desac-replay
  labels: {app: desac, role: replay}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app: desac, role: replay}
  template:
    metadata:
      labels: {app: desac, role: replay}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      terminationGracePeriodSeconds: 30  # SIGTERM writes a final checkpoint
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: replay
          image: desac:latest
          imagePullPolicy: IfNotPresent  # an image loaded into the cluster (README, "On Kubernetes")
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          command: ["/opt/desac/bin/desac-replay"]  # `desac replay` without LibTorch: 28 MB instead of 178 MB
          args: ["--listen", "0.0.0.0:50051", "--preset", "fast",
                 "--checkpoint-dir", "/replay", "--checkpoint-every-s", "30",
                 "--token-file", "/etc/desac/token", "--tls-ca", "/etc/desac-tls/ca.pem",
                 "--tls-cert", "/etc/desac-tls/cert.pem", "--tls-key", "/etc/desac-tls/key.pem", "--mtls",
                 "--metrics-listen", "0.0.0.0:9100"]
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9100}
          # kubelet's gRPC probe cannot speak TLS: the port answering is the check.
          readinessProbe:
            tcpSocket: {port: 50051}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: 50051}
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "2", memory: 2Gi}
          volumeMounts:
            - {name: token, mountPath: /etc/desac, readOnly: true}
            - {name: tls, mountPath: /etc/desac-tls, readOnly: true}
            - {name: checkpoint, mountPath: /replay}
      volumes:
        - name: token
          secret: {secretName: desac-token}
        - name: tls
          secret: {secretName: desac-tls}
        - name: checkpoint
          persistentVolumeClaim: {claimName: desac-replay}
---
apiVersion: v1
kind: Service
metadata:
  name: desac-replay
spec:
  selector: {app: desac, role: replay}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
