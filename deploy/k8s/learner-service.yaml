# Where actors and `learner ctl` reach the learner: learner:50051 inside the cluster; its
# metrics and dashboard on learner:9464 (`kubectl port-forward svc/learner 9464`).
apiVersion: v1
kind: Service
metadata:
  name: learner
  labels:
    app.kubernetes.io/name: learner
spec:
  selector:
    app.kubernetes.io/name: learner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: http
      port: 9464
      targetPort: http
