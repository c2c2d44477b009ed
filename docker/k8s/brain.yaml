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
          args: ["--listen", "0.0.0.0:50051", "--db", "/var/lib/behact/brain.db"]
          ports: [{ name: grpc, containerPort: 50051 }]
          env:
            - name: BEHACT_LLM_BASE_URL
              valueFrom: { configMapKeyRef: { name: behact-config, key: BEHACT_LLM_BASE_URL } }
            - name: BEHACT_LLM_MODEL
              valueFrom: { configMapKeyRef: { name: behact-config, key: BEHACT_LLM_MODEL } }
            - name: BEHACT_LLM_API_KEY
              valueFrom: { secretKeyRef: { name: behact-secrets, key: llm-api-key } }
          readinessProbe: { grpc: { port: 50051 }, periodSeconds: 5 }
          livenessProbe: { grpc: { port: 50051 }, periodSeconds: 10, failureThreshold: 3 }
          resources:
            requests: { cpu: 250m, memory: 256Mi }
            limits: { memory: 1Gi }
          volumeMounts: [{ name: data, mountPath: /var/lib/behact }]
      volumes: [{ name: data, emptyDir: {} }]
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
