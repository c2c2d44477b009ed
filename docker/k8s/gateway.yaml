# Gateways, several behind one Service, all with the same cell list. Jobs live in the shared
# PostgreSQL database; a gateway drives a cell only while it holds that cell's lease, so any replica
# may take any request and a rolling update replaces them one by one.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  namespace: behact
  labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: behact }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: gateway }
  template:
    metadata:
      labels: { app.kubernetes.io/name: gateway, app.kubernetes.io/part-of: behact }
      annotations: { prometheus.io/scrape: "true", prometheus.io/port: "8080" }
    spec:
      terminationGracePeriodSeconds: 30
      securityContext: { runAsNonRoot: true, runAsUser: 10001 }
      containers:
        - name: gateway
          image: localhost/behact-gateway:latest
          args:
            - --listen=0.0.0.0:8080
            # The names clients use: port-forward (localhost) and the Service inside the cluster.
            - --allowed-host=localhost
            - --allowed-host=127.0.0.1
            - --allowed-host=gateway
            - --allowed-host=gateway.behact.svc.cluster.local
            - --brain=brain:50051
            - --actor=dns:///actor-headless.behact.svc.cluster.local:50052
            # NAME=BRIDGE_HOST:PORT,SIM_HOST:PORT: each cell's Service (cell-a.yaml, cell-b.yaml).
            - --cell-endpoint=cell-a=cell-a:50054,cell-a:50055
            - --cell-endpoint=cell-b=cell-b:50054,cell-b:50055
          env:
            - name: BEHACT_API_TOKEN
              valueFrom: { secretKeyRef: { name: behact-secrets, key: api-token } }
            - name: BEHACT_DB_URL
              valueFrom: { secretKeyRef: { name: behact-postgres, key: db-url } }
            # The pod's name identifies this gateway in the cell leases and the job records.
            - name: BEHACT_GATEWAY_ID
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
          ports: [{ name: http, containerPort: 8080 }]
          readinessProbe: { httpGet: { path: /readyz, port: http }, periodSeconds: 5 }
          livenessProbe: { httpGet: { path: /healthz, port: http }, periodSeconds: 10, failureThreshold: 3 }
          resources:
            requests: { cpu: 250m, memory: 128Mi }
            limits: { memory: 512Mi }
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
