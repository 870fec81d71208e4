# A Prometheus scrape configuration for LTLZero on Kubernetes, by the pods' annotations
# (prometheus.io/scrape, prometheus.io/port, prometheus.io/path, prometheus.io/scheme), which
# the learner's StatefulSet and the actors' Deployment in deploy/k8s carry. Outside
# Kubernetes, list the targets instead: the learner's --http-listen and each actor's.
# A learner given --tls-cert serves its metrics over HTTPS: Prometheus must trust the CA
# that signed it (the ltlzero-tls secret's ca.crt, mounted at the path below).
global:
  scrape_interval: 15s
scrape_configs:
  - job_name: ltlzero
    # Used for the targets whose scheme is https (the learner); the actors serve plain HTTP.
    tls_config:
      ca_file: /etc/prometheus/ltlzero/ca.crt
      server_name: learner
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_part_of]
        regex: ltlzero
        action: keep
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
        regex: "true"
        action: keep
      - source_labels: [__address__, __meta_kubernetes_pod_annotation_prometheus_io_port]
        regex: '([^:]+)(?::\d+)?;(\d+)'
        replacement: '$1:$2'
        target_label: __address__
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
        regex: (.+)
        target_label: __metrics_path__
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scheme]
        regex: (https?)
        target_label: __scheme__
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
