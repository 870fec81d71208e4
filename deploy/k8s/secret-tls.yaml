# The learner's certificate and key, and the CA actors trust. Placeholders: replace them,
# e.g. kubectl create secret generic ltlzero-tls --from-file=tls.crt --from-file=tls.key \
#   --from-file=ca.crt --dry-run=client -o yaml > deploy/k8s/secret-tls.yaml
# The certificate must be for the name `learner` (the Service) — actors check it.
apiVersion: v1
kind: Secret
metadata:
  name: ltlzero-tls
type: Opaque
stringData:
  tls.crt: replace-me
  tls.key: replace-me
  ca.crt: replace-me
