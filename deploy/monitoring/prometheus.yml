# A Prometheus scrape configuration for LTLZero on Kubernetes, by the pods' annotations
# (prometheus.io/scrape, prometheus.io/port, prometheus.io/path), which the learner's
# StatefulSet and the actors' Deployment in deploy/k8s carry. Outside Kubernetes, list
# the targets instead: the learner's --http-listen and each actor's.
global:
  scrape_interval: 15s
scrape_configs:
  - job_name: ltlzero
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
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
