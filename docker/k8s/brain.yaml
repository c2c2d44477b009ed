apiVersion: apps/v1
kind: Deployment
metadata:
  name: brain
  namespace: behact
  labels: { app.kubernetes.io/name: brain, app.kubernetes.io/part-of: behact }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: brain }
  template:
    metadata:
      labels: { app.kubernetes.io/name: brain, app.kubernetes.io/part-of: behact }
    spec:
      terminationGracePeriodSeconds: 30
      securityContext: { runAsNonRoot: true, runAsUser: 10001 }
      containers:
        - name: brain
          image: localhost/behact-brain:latest
          # Every replica keeps the knowledge base in the shared PostgreSQL database (BEHACT_DB_URL)
          # and checks it for the others' changes every --kb-refresh-ms (default 1000).
          args: ["--listen", "0.0.0.0:50051"]
          ports: [{ name: grpc, containerPort: 50051 }]
          env:
            - name: BEHACT_LLM_BASE_URL
              valueFrom: { configMapKeyRef: { name: behact-config, key: BEHACT_LLM_BASE_URL } }
            - name: BEHACT_LLM_MODEL
              valueFrom: { configMapKeyRef: { name: behact-config, key: BEHACT_LLM_MODEL } }
            - name: BEHACT_LLM_API_KEY
              valueFrom: { secretKeyRef: { name: behact-secrets, key: llm-api-key } }
            - name: BEHACT_DB_URL
              valueFrom: { secretKeyRef: { name: behact-postgres, key: db-url } }
          readinessProbe: { grpc: { port: 50051 }, periodSeconds: 5 }
          livenessProbe: { grpc: { port: 50051 }, periodSeconds: 10, failureThreshold: 3 }
          resources:
            requests: { cpu: 250m, memory: 256Mi }
            limits: { memory: 1Gi }
---
apiVersion: v1
kind: Service
metadata:
  name: brain
  namespace: behact
  labels: { app.kubernetes.io/name: brain, app.kubernetes.io/part-of: behact }
spec:
  selector: { app.kubernetes.io/name: brain }
  ports: [{ name: grpc, port: 50051, targetPort: grpc }]
