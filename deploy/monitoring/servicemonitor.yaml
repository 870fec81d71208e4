# For clusters run by the Prometheus Operator (it defines the ServiceMonitor kind): scrape
# the learner Service's `http` port. Not part of deploy/k8s's kustomization, since plain
# clusters lack the kind; apply it beside: kubectl apply -f deploy/monitoring/servicemonitor.yaml
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: learner
  labels:
    app.kubernetes.io/part-of: ltlzero
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: learner
  endpoints:
    - port: http
      path: /metrics
      interval: 15s
      # The learner serves TLS (--tls-cert) on this port too; trust the CA actors trust.
      scheme: https
      tlsConfig:
        serverName: learner
        ca:
          secret:
            name: ltlzero-tls
            key: ca.crt
