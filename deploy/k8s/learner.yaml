# The learner: a Job, since training ends (exit 0 once its updates are done,
# and the Job is complete), behind a Service (actors subscribe to its weights;
# `desac status --learner desac-learner:50052` asks what it does). Checkpoints
# and metrics go to a PersistentVolumeClaim, so a restarted or rescheduled pod
# resumes the run (--resume-if-exists) instead of starting over; stopped by
# SIGTERM mid-run (a drain, an eviction) it exits 75, so that the Job runs it
# again rather than counting the run done. To train again, delete the Job and
# the claim's run folder (or pick another --out).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: desac-runs
  labels: {app: desac}
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests: {storage: 2Gi}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: desac-learner
  labels: {app: desac, role: learner}
spec:
  completions: 1
  parallelism: 1
  backoffLimit: 20  # failed attempts (each resumes from the last checkpoint) before the Job gives up
  template:
    metadata:
      labels: {app: desac, role: learner}
      annotations: {prometheus.io/scrape: "true", prometheus.io/port: "9100", prometheus.io/path: /metrics}
    spec:
      restartPolicy: OnFailure
      terminationGracePeriodSeconds: 60  # SIGTERM writes a final checkpoint
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001, fsGroup: 10001}
      containers:
        - name: learner
          image: desac:latest
          imagePullPolicy: IfNotPresent  # an image loaded into the cluster (README, "On Kubernetes")
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          args: ["learner", "--listen", "0.0.0.0:50052", "--replay", "desac-replay:50051",
                 "--preset", "fast", "--algo", "desac", "--out", "/runs/learner", "--resume-if-exists",
                 "--token-file", "/etc/desac/token", "--tls-ca", "/etc/desac-tls/ca.pem",
                 "--tls-cert", "/etc/desac-tls/cert.pem", "--tls-key", "/etc/desac-tls/key.pem", "--mtls",
                 "--metrics-listen", "0.0.0.0:9100", "--stopped-exit-code", "75"]
          ports:
            - {name: grpc, containerPort: 50052}
            - {name: metrics, containerPort: 9100}
          # kubelet's gRPC probe cannot speak TLS: the port answering is the check.
          readinessProbe:
            tcpSocket: {port: 50052}
            periodSeconds: 5
          livenessProbe:
            tcpSocket: {port: 50052}
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {cpu: "4", memory: 4Gi}
          volumeMounts:
            - {name: token, mountPath: /etc/desac, readOnly: true}
            - {name: tls, mountPath: /etc/desac-tls, readOnly: true}
            - {name: runs, mountPath: /runs}
      volumes:
        - name: token
          secret: {secretName: desac-token}
        - name: tls
          secret: {secretName: desac-tls}
        - name: runs
          persistentVolumeClaim: {claimName: desac-runs}
---
apiVersion: v1
kind: Service
metadata:
  name: desac-learner
spec:
  selector: {app: desac, role: learner}
  ports:
    - {name: grpc, port: 50052, targetPort: grpc}
