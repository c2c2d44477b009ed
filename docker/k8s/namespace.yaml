apiVersion: v1
kind: Namespace
metadata:
  name: behact
  labels:
    app.kubernetes.io/part-of: behact
