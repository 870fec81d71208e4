# Where actors and `learner ctl` reach the learner: learner:50051 inside the cluster.
apiVersion: v1
kind: Service
metadata:
  name: learner
spec:
  selector:
    app.kubernetes.io/name: learner
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
