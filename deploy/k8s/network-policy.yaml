# Only the service's own pods reach the replay and the learner: actors and
# the learner call the replay, actors call the learner. Nothing else gets in
# (kubectl port-forward still works for `desac status`) but scrapes of the
# metrics port, 9100, from anywhere (Prometheus usually runs in another
# namespace; narrow the rule to its namespace where you know it).
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: desac-replay
spec:
  podSelector: {matchLabels: {app: desac, role: replay}}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector: {matchExpressions: [{key: role, operator: In, values: [learner, actor]}]}
      ports:
        - {protocol: TCP, port: 50051}
    - ports:
        - {protocol: TCP, port: 9100}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: desac-learner
spec:
  podSelector: {matchLabels: {app: desac, role: learner}}
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector: {matchLabels: {app: desac, role: actor}}
      ports:
        - {protocol: TCP, port: 50052}
    - ports:
        - {protocol: TCP, port: 9100}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: desac-actor
spec:
  podSelector: {matchLabels: {app: desac, role: actor}}
  policyTypes: [Ingress]
  ingress:  # actors serve only their metrics
    - ports:
        - {protocol: TCP, port: 9100}
