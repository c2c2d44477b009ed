# One gateway per fleet: it owns the job database (SQLite on a persistent volume), so it runs
# as a single replica with Recreate updates.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gateway-data
  namespace: behact
  labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: behact }
spec:
  accessModes: [ReadWriteOnce]
  resources: { requests: { storage: 1Gi } }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  namespace: behact
  labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: behact }
spec:
  replicas: 1
  strategy: { type: Recreate }
  selector:
    matchLabels: { app.kubernetes.io/name: gateway }
  template:
    metadata:
      labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: behact }
      annotations: { prometheus.io/scrape: "true", prometheus.io/port: "8080" }
    spec:
      terminationGracePeriodSeconds: 30
      securityContext: { runAsNonRoot: true, runAsUser: 10001, fsGroup: 10001 }
      containers:
        - name: gateway
          image: localhost/behact-gateway:latest
          args:
            - --listen=0.0.0.0:8080
            - --brain=brain:50051
            - --actor=actor:50052
            - --bridge=arm-0.arm:50054
            - --sim=arm-0.arm:50055
            - --db=/var/lib/behact/gateway.db
          env:
            - name: BEHACT_API_TOKEN
              valueFrom: { secretKeyRef: { name: behact-secrets, key: api-token } }
          ports: [{ name: http, containerPort: 8080 }]
          readinessProbe: { httpGet: { path: /readyz, port: http }, periodSeconds: 5 }
          livenessProbe: { httpGet: { path: /healthz, port: http }, periodSeconds: 10, failureThreshold: 3 }
          resources:
            requests: { cpu: 250m, memory: 128Mi }
            limits: { memory: 512Mi }
          volumeMounts: [{ name: data, mountPath: /var/lib/behact }]
      volumes:
        - name: data
          persistentVolumeClaim: { claimName: gateway-data }
---
apiVersion: v1
kind: Service
metadata:
  name: gateway
  namespace: behact
  labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: behact }
spec:
  selector: { app.kubernetes.io/name: gateway }
  ports: [{ name: http, port: 8080, targetPort: http }]
