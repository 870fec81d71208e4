# Actors: each joins whichever experiment is running on the learner, plays episodes on one
# core, reconnects after learner restarts, and waits for the next experiment when one
# ends. Scale with: kubectl scale deployment/actor --replicas=64
apiVersion: apps/v1
kind: Deployment
metadata:
  name: actor
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: actor
  template:
    metadata:
      labels:
        app.kubernetes.io/name: actor
      # deploy/monitoring/prometheus.yml scrapes pods by these.
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9465"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsUser: 10001
      containers:
        - name: actor
          image: ltlzero
          command: ["actor"]
          args:
            - run
            - --learner=https://learner:50051
            - --tls-ca=/tls/ca.crt
            - --http-listen=0.0.0.0:9465
          env:
            - name: LTLZERO_TOKEN
              valueFrom:
                secretKeyRef:
                  name: ltlzero-token
                  key: token
            # candle reads this once: one core per actor.
            - name: RAYON_NUM_THREADS
              value: "1"
          ports:
            - name: metrics
              containerPort: 9465
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "1"
              memory: 2Gi
          volumeMounts:
            - name: tls
              mountPath: /tls
              readOnly: true
      volumes:
        - name: tls
          secret:
            secretName: ltlzero-tls
            items:
              - key: ca.crt
                path: ca.crt
