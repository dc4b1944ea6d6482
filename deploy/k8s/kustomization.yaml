# kubectl create secret generic desac-token --from-file=token=deploy/token   # once
# deploy/make-tls.sh deploy/tls                                              # once
# kubectl create secret generic desac-tls --from-file=deploy/tls/ca.pem \
#   --from-file=deploy/tls/cert.pem --from-file=deploy/tls/key.pem            # once
# kubectl apply -k deploy/k8s
resources:
  - replay.yaml
  - learner.yaml
  - actor.yaml
  - network-policy.yaml
