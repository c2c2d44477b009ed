apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - config.yaml
  - postgres.yaml
  - brain.yaml
  - actor.yaml
  - cell-a.yaml
  - cell-b.yaml
  - gateway.yaml
