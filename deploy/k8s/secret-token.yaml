# The bearer token every call to the learner needs. Placeholder: replace it, e.g.
#   kubectl create secret generic ltlzero-token --from-literal=token="$(openssl rand -hex 32)" \
#     --dry-run=client -o yaml > deploy/k8s/secret-token.yaml
apiVersion: v1
kind: Secret
metadata:
  name: ltlzero-token
type: Opaque
stringData:
  token: replace-me-with-a-long-random-token
