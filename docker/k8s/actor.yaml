apiVersion: apps/v1
kind: Deployment
metadata:
  name: actor
  namespace: behact
  labels: { app.kubernetes.io/name: actor, app.kubernetes.io/part-of: behact }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: actor }
  template:
    metadata:
      labels: { app.kubernetes.io/name: actor, app.kubernetes.io/part-of: behact }
      annotations: { prometheus.io/scrape: "true", prometheus.io/port: "9102" }
    spec:
      terminationGracePeriodSeconds: 30
      securityContext: { runAsNonRoot: true, runAsUser: 10001 }
      containers:
        - name: actor
          image: localhost/behact-actor:latest
          args: ["--listen", "0.0.0.0:50052", "--metrics-port", "9102", "--threads", "2",
                 "--model", "/opt/behact/models/behact_cpu.pt"]
          env: [{ name: OPENBLAS_NUM_THREADS, value: "1" }]
          ports:
            - { name: grpc, containerPort: 50052 }
            - { name: metrics, containerPort: 9102 }
          readinessProbe: { grpc: { port: 50052 }, periodSeconds: 5 }
          livenessProbe: { grpc: { port: 50052 }, periodSeconds: 10, failureThreshold: 3, initialDelaySeconds: 10 }
          resources:
            requests: { cpu: "2", memory: 1Gi }
            limits: { memory: 4Gi }
---
# Headless: the name resolves to every ready replica's address, and each gateway spreads its calls
# over all of them (gRPC round_robin on dns:///actor-headless.behact.svc.cluster.local:50052, with
# health checks). A ClusterIP would pin each gateway's one HTTP/2 connection to one replica.
apiVersion: v1
kind: Service
metadata:
  name: actor-headless
  namespace: behact
  labels: { app.kubernetes.io/name: actor, app.kubernetes.io/part-of: behact }
spec:
  clusterIP: None
  selector: { app.kubernetes.io/name: actor }
  ports:
    - { name: grpc, port: 50052, targetPort: grpc }
    - { name: metrics, port: 9102, targetPort: metrics }
---
# Actor replicas follow load: inference is CPU-bound, so CPU utilisation tracks queue depth.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: actor
  namespace: behact
  labels: { app.kubernetes.io/name: actor, app.kubernetes.io/part-of: behact }
spec:
  scaleTargetRef: { apiVersion: apps/v1, kind: Deployment, name: actor }
  minReplicas: 1
  maxReplicas: 8
  metrics:
    - type: Resource
      resource: { name: cpu, target: { type: Utilization, averageUtilization: 70 } }
  behavior:
    scaleDown: { stabilizationWindowSeconds: 120 }
