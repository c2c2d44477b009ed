# The cell, the task list and the DDS configuration, shared by every pod. Create the full
# cell/tasks content with:
#   kubectl -n behact create configmap behact-config --from-file=configs/ --from-file=docker/cyclonedds.xml \
#     --dry-run=client -o yaml | kubectl apply -f -
# The images already carry the same files; this ConfigMap lets a cell be re-calibrated without a rebuild.
apiVersion: v1
kind: ConfigMap
metadata:
  name: behact-config
  namespace: behact
  labels:
    app.kubernetes.io/part-of: behact
data:
  cyclonedds.xml: |
    <CycloneDDS><Domain id="any"><General><Interfaces><NetworkInterface name="lo"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>
    <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex><Peers><Peer address="127.0.0.1"/></Peers>
    </Discovery></Domain></CycloneDDS>
  BEHACT_LLM_BASE_URL: ""
  BEHACT_LLM_MODEL: ""
---
# Fill with: kubectl -n behact create secret generic behact-secrets \
#   --from-literal=api-token=... --from-literal=llm-api-key=...
apiVersion: v1
kind: Secret
metadata:
  name: behact-secrets
  namespace: behact
  labels:
    app.kubernetes.io/part-of: behact
type: Opaque
stringData:
  api-token: ""
  llm-api-key: ""
