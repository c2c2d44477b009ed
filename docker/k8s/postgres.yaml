# One PostgreSQL server for the fleet: the gateways' job store and the brains' knowledge base.
# The Secret below carries a placeholder password. Replace it before the first start (the cluster is
# created with the password it finds then), keeping the two keys in step; use URL-safe characters:
#   pw=$(openssl rand -hex 24)
#   kubectl -n behact create secret generic behact-postgres --from-literal=password="$pw" \
#     --from-literal=db-url="postgresql://behact:$pw@postgres:5432/behact" --dry-run=client -o yaml | kubectl apply -f -
apiVersion: v1
kind: Secret
metadata:
  name: behact-postgres
  namespace: behact
  labels: { app.kubernetes.io/name: postgres, app.kubernetes.io/part-of: behact }
type: Opaque
stringData:
  password: change-me
  db-url: postgresql://behact:change-me@postgres:5432/behact
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: postgres
  namespace: behact
  labels: { app.kubernetes.io/name: postgres, app.kubernetes.io/part-of: behact }
spec:
  serviceName: postgres
  replicas: 1
  selector:
    matchLabels: { app.kubernetes.io/name: postgres }
  template:
    metadata:
      labels: { app.kubernetes.io/name: postgres, app.kubernetes.io/part-of: behact }
    spec:
      terminationGracePeriodSeconds: 30
      # The image's postgres user (uid/gid 999). OnRootMismatch leaves the data folder's mode alone
      # once the volume's root is right: postgres refuses a data folder the group may write.
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        runAsGroup: 999
        fsGroup: 999
        fsGroupChangePolicy: OnRootMismatch
      containers:
        - name: postgres
          image: localhost/behact-postgres:latest
          env:
            - { name: POSTGRES_USER, value: behact }
            - { name: POSTGRES_DB, value: behact }
            - name: POSTGRES_PASSWORD
              valueFrom: { secretKeyRef: { name: behact-postgres, key: password } }
          ports: [{ name: postgres, containerPort: 5432 }]
          # The first start runs initdb before the server listens.
          startupProbe: { exec: { command: [pg_isready, -q, -h, 127.0.0.1] }, periodSeconds: 2, failureThreshold: 60 }
          readinessProbe: { exec: { command: [pg_isready, -q, -h, 127.0.0.1] }, periodSeconds: 5 }
          livenessProbe: { exec: { command: [pg_isready, -q, -h, 127.0.0.1] }, periodSeconds: 10, failureThreshold: 6 }
          resources:
            requests: { cpu: 250m, memory: 256Mi }
            limits: { memory: 1Gi }
          volumeMounts: [{ name: data, mountPath: /var/lib/postgresql/data }]
  volumeClaimTemplates:
    - metadata:
        name: data
        labels: { app.kubernetes.io/name: postgres, app.kubernetes.io/part-of: behact }
      spec:
        accessModes: [ReadWriteOnce]
        resources: { requests: { storage: 5Gi } }
---
apiVersion: v1
kind: Service
metadata:
  name: postgres
  namespace: behact
  labels: { app.kubernetes.io/name: postgres, app.kubernetes.io/part-of: behact }
spec:
  selector: { app.kubernetes.io/name: postgres }
  ports: [{ name: postgres, port: 5432, targetPort: postgres }]
