# kubectl create secret generic desac-token --from-file=token=deploy/token   # once
# kubectl apply -k deploy/k8s
resources:
  - replay.yaml
  - learner.yaml
  - actor.yaml
  - network-policy.yaml
