# kubectl apply -k deploy/k8s: one learner (StatefulSet with its data volume, Service) and
# actors (Deployment; its replica count is the scale knob). Replace the placeholder
# secrets first (see deploy/README.md).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: ltlzero
resources:
  - secret-token.yaml
  - secret-tls.yaml
  - learner-service.yaml
  - learner-statefulset.yaml
  - actor-deployment.yaml
images:
  - name: ltlzero
    newName: ltlzero
    newTag: latest
