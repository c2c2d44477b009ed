apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - namespace.yaml
  - config.yaml
  - brain.yaml
  - actor.yaml
  - arm.yaml
  - gateway.yaml
