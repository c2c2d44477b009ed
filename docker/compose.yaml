# The whole stack from the images of docker/Dockerfile.
#   cd docker && cp .env.example .env && podman-compose up   (or: docker compose up)
# DDS stays loopback-only: the bridge shares the simulator's network namespace
# (network_mode: service:sim), so arm traffic never leaves the pair. Everything else talks gRPC
# on the compose network; only the gateway's port is published, on the host's loopback.
name: behact

x-build: &build
  context: ..
  dockerfile: docker/Dockerfile

x-dds-env: &dds-env
  CYCLONEDDS_URI: file:///opt/behact/docker/cyclonedds.xml
  OPENBLAS_NUM_THREADS: "1"

services:
  sim:
    build: { <<: *build, target: sim }
    image: localhost/behact-sim:latest
    command: ["--listen", "0.0.0.0:50055", "--dds-domain", "0"]
    environment: *dds-env
    volumes: ["./cyclonedds.xml:/opt/behact/docker/cyclonedds.xml:ro"]
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50055"]
      interval: 5s
      timeout: 3s
      retries: 12
    stop_grace_period: 10s

  bridge:
    build: { <<: *build, target: bridge }
    image: localhost/behact-bridge:latest
    network_mode: "service:sim"
    command: ["--listen", "0.0.0.0:50054", "--dds-domain", "0"]
    environment: *dds-env
    volumes: ["./cyclonedds.xml:/opt/behact/docker/cyclonedds.xml:ro"]
    depends_on:
      sim: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50054"]
      interval: 5s
      timeout: 3s
      retries: 12
    stop_grace_period: 10s

  actor:
    build: { <<: *build, target: actor }
    image: localhost/behact-actor:latest
    command: ["--listen", "0.0.0.0:50052", "--metrics-port", "9102", "--model", "/opt/behact/models/behact_cpu.pt"]
    environment: { OPENBLAS_NUM_THREADS: "1" }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50052"]
      interval: 5s
      timeout: 3s
      retries: 24
    stop_grace_period: 10s

  brain:
    build: { <<: *build, target: brain }
    image: localhost/behact-brain:latest
    command: ["--listen", "0.0.0.0:50051", "--db", "/var/lib/behact/brain.db"]
    environment:
      BEHACT_LLM_BASE_URL: ${BEHACT_LLM_BASE_URL:-}
      BEHACT_LLM_MODEL: ${BEHACT_LLM_MODEL:-}
      BEHACT_LLM_API_KEY: ${BEHACT_LLM_API_KEY:-}
    volumes: ["brain-data:/var/lib/behact"]
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50051"]
      interval: 5s
      timeout: 3s
      retries: 12
    stop_grace_period: 10s

  gateway:
    build: { <<: *build, target: gateway }
    image: localhost/behact-gateway:latest
    command:
      # 0.0.0.0 inside the container's own network namespace; the port is published on the host's
      # loopback only (below). Set BEHACT_API_TOKEN to require a token (it then applies; the
      # opt-out only allows starting without one).
      - --listen=0.0.0.0:8080
      - --insecure-no-token
      - --brain=brain:50051
      - --actor=actor:50052
      - --bridge=sim:50054
      - --sim=sim:50055
      - --db=/var/lib/behact/gateway.db
    environment:
      BEHACT_API_TOKEN: ${BEHACT_API_TOKEN:-}
    ports: ["127.0.0.1:${BEHACT_HTTP_PORT:-8080}:8080"]
    volumes: ["gateway-data:/var/lib/behact"]
    depends_on:
      sim: { condition: service_healthy }
      bridge: { condition: service_healthy }
      actor: { condition: service_healthy }
      brain: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "http://127.0.0.1:8080/readyz"]
      interval: 5s
      timeout: 3s
      retries: 12
    stop_grace_period: 10s

volumes:
  brain-data: {}
  gateway-data: {}
