# One learner. Its data directory (experiments, episode logs, checkpoints) is a persistent
# volume, so a restarted pod resumes every running experiment.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: learner
spec:
  serviceName: learner
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: learner
  template:
    metadata:
      labels:
        app.kubernetes.io/name: learner
      # deploy/monitoring/prometheus.yml scrapes pods by these.
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
        prometheus.io/path: /metrics
        # The learner serves TLS (--tls-cert), on this port too.
        prometheus.io/scheme: https
    spec:
      securityContext:
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: learner
          image: ltlzero
          args:
            - serve
            - --listen=0.0.0.0:50051
            - --health-listen=0.0.0.0:8081
            # /metrics (no token) and the dashboard at / (the token), over HTTPS with the
            # same certificate as gRPC.
            - --http-listen=0.0.0.0:9464
            - --data-dir=/data
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
          env:
            - name: LTLZERO_TOKEN
              valueFrom:
                secretKeyRef:
                  name: ltlzero-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50051
            - name: health
              containerPort: 8081
            - name: http
              containerPort: 9464
          # The standard gRPC health service, on a plain-text port of its own (kubelet's
          # gRPC probes speak no TLS).
          readinessProbe:
            grpc:
              port: 8081
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 8081
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests:
              cpu: "2"
              memory: 2Gi
            limits:
              memory: 8Gi
          volumeMounts:
            - name: data
              mountPath: /data
            - name: tls
              mountPath: /tls
              readOnly: true
      volumes:
        - name: tls
          secret:
            secretName: ltlzero-tls
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 10Gi
