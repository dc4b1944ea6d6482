# kubectl apply -k deploy/k8s
resources:
  - replay.yaml
  - learner.yaml
  - actor.yaml
