# One cell: the robot bridge next to its arm, one pod, so that DDS stays on the pod's loopback. Here
# the arm is the simulator, a second container of the pod. For a real cell, drop the sim container,
# run the pod on the cell's computer (nodeSelector) with hostNetwork: true and the cell's own DDS
# configuration. Another cell: copy this file with the name changed throughout, list it in
# kustomization.yaml and give every gateway a --cell-endpoint for it (gateway.yaml).
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: cell-a
  namespace: behact
  labels: { app.kubernetes.io/name: cell, app.kubernetes.io/instance: cell-a, app.kubernetes.io/part-of: behact }
spec:
  serviceName: cell-a
  replicas: 1
  selector:
    matchLabels: { app.kubernetes.io/name: cell, app.kubernetes.io/instance: cell-a }
  template:
    metadata:
      labels: { app.kubernetes.io/name: cell, app.kubernetes.io/instance: cell-a, app.kubernetes.io/part-of: behact }
    spec:
      terminationGracePeriodSeconds: 30
      securityContext: { runAsNonRoot: true, runAsUser: 10001 }
      containers:
        - name: bridge
          image: localhost/behact-bridge:latest
          args: ["--listen", "0.0.0.0:50054", "--dds-domain", "0"]
          env: [{ name: CYCLONEDDS_URI, value: "file:///etc/behact/cyclonedds.xml" }]
          ports: [{ name: bridge, containerPort: 50054 }]
          readinessProbe: { grpc: { port: 50054 }, periodSeconds: 5 }
          livenessProbe: { grpc: { port: 50054 }, periodSeconds: 10, failureThreshold: 3 }
          resources:
            requests: { cpu: 500m, memory: 256Mi }
            limits: { memory: 1Gi }
          volumeMounts: [{ name: config, mountPath: /etc/behact, readOnly: true }]
        - name: sim
          image: localhost/behact-sim:latest
          args: ["--listen", "0.0.0.0:50055", "--dds-domain", "0"]
          env: [{ name: CYCLONEDDS_URI, value: "file:///etc/behact/cyclonedds.xml" }]
          ports: [{ name: sim, containerPort: 50055 }]
          readinessProbe: { grpc: { port: 50055 }, periodSeconds: 5 }
          livenessProbe: { grpc: { port: 50055 }, periodSeconds: 10, failureThreshold: 3 }
          resources:
            requests: { cpu: "1", memory: 256Mi }
            limits: { memory: 1Gi }
          volumeMounts: [{ name: config, mountPath: /etc/behact, readOnly: true }]
      volumes:
        - name: config
          configMap: { name: behact-config, items: [{ key: cyclonedds.xml, path: cyclonedds.xml }] }
---
# The cell's stable address for the gateways: the bridge and the simulator's SimControl.
apiVersion: v1
kind: Service
metadata:
  name: cell-a
  namespace: behact
  labels: { app.kubernetes.io/name: cell, app.kubernetes.io/instance: cell-a, app.kubernetes.io/part-of: behact }
spec:
  selector: { app.kubernetes.io/name: cell, app.kubernetes.io/instance: cell-a }
  ports:
    - { name: bridge, port: 50054, targetPort: bridge }
    - { name: sim, port: 50055, targetPort: sim }
