# The fleet layout on one host, from the images of docker/Dockerfile: PostgreSQL, two simulated
# cells, two actors, one brain and two gateways sharing the cells and the job database.
#   cd docker && podman-compose -f compose.fleet.yaml up -d   (or: docker compose -f compose.fleet.yaml up -d)
# Gateway A answers on 127.0.0.1:8080, gateway B on 127.0.0.1:8081; either takes commands for either
# cell. Each cell's bridge shares its simulator's network namespace (network_mode: service:sim-a), so
# DDS stays inside the pair and sim-a names both the bridge (50054) and SimControl (50055). The
# database password comes from BEHACT_POSTGRES_PASSWORD in docker/.env (URL-safe characters); it is
# fixed when the postgres-data volume is first created.
name: behact-fleet

x-build: &build
  context: ..
  dockerfile: docker/Dockerfile

x-dds-env: &dds-env
  CYCLONEDDS_URI: file:///opt/behact/docker/cyclonedds.xml
  OPENBLAS_NUM_THREADS: "1"

x-db-env: &db-env
  BEHACT_DB_URL: postgresql://behact:${BEHACT_POSTGRES_PASSWORD:-change-me}@postgres:5432/behact

x-probe: &probe
  interval: 5s
  timeout: 3s
  retries: 12

services:
  postgres:
    build: { <<: *build, target: postgres }
    image: localhost/behact-postgres:latest
    environment:
      POSTGRES_USER: behact
      POSTGRES_DB: behact
      POSTGRES_PASSWORD: ${BEHACT_POSTGRES_PASSWORD:-change-me}
    volumes: ["postgres-data:/var/lib/postgresql/data"]
    healthcheck:
      test: ["CMD", "pg_isready", "-q", "-h", "127.0.0.1"]
      <<: *probe
    stop_grace_period: 10s

  sim-a:
    build: { <<: *build, target: sim }
    image: localhost/behact-sim:latest
    command: ["--listen", "0.0.0.0:50055", "--dds-domain", "0"]
    environment: *dds-env
    volumes: ["./cyclonedds.xml:/opt/behact/docker/cyclonedds.xml:ro"]
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50055"]
      <<: *probe
    stop_grace_period: 10s

  bridge-a:
    build: { <<: *build, target: bridge }
    image: localhost/behact-bridge:latest
    network_mode: "service:sim-a"
    command: ["--listen", "0.0.0.0:50054", "--dds-domain", "0"]
    environment: *dds-env
    volumes: ["./cyclonedds.xml:/opt/behact/docker/cyclonedds.xml:ro"]
    depends_on:
      sim-a: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50054"]
      <<: *probe
    stop_grace_period: 10s

  sim-b:
    build: { <<: *build, target: sim }
    image: localhost/behact-sim:latest
    command: ["--listen", "0.0.0.0:50055", "--dds-domain", "0"]
    environment: *dds-env
    volumes: ["./cyclonedds.xml:/opt/behact/docker/cyclonedds.xml:ro"]
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50055"]
      <<: *probe
    stop_grace_period: 10s

  bridge-b:
    build: { <<: *build, target: bridge }
    image: localhost/behact-bridge:latest
    network_mode: "service:sim-b"
    command: ["--listen", "0.0.0.0:50054", "--dds-domain", "0"]
    environment: *dds-env
    volumes: ["./cyclonedds.xml:/opt/behact/docker/cyclonedds.xml:ro"]
    depends_on:
      sim-b: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50054"]
      <<: *probe
    stop_grace_period: 10s

  actor-a:
    build: { <<: *build, target: actor }
    image: localhost/behact-actor:latest
    command: ["--listen", "0.0.0.0:50052", "--metrics-port", "9102", "--model", "/opt/behact/models/behact_cpu.pt"]
    environment: { OPENBLAS_NUM_THREADS: "1" }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50052"]
      <<: *probe
      retries: 24
    stop_grace_period: 10s

  actor-b:
    build: { <<: *build, target: actor }
    image: localhost/behact-actor:latest
    command: ["--listen", "0.0.0.0:50052", "--metrics-port", "9102", "--model", "/opt/behact/models/behact_cpu.pt"]
    environment: { OPENBLAS_NUM_THREADS: "1" }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50052"]
      <<: *probe
      retries: 24
    stop_grace_period: 10s

  brain:
    build: { <<: *build, target: brain }
    image: localhost/behact-brain:latest
    command: ["--listen", "0.0.0.0:50051"]
    environment: *db-env
    depends_on:
      postgres: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50051"]
      <<: *probe
    stop_grace_period: 10s

  gateway-a:
    build: { <<: *build, target: gateway }
    image: localhost/behact-gateway:latest
    command: &gateway-args
      # 0.0.0.0 inside the container's own network namespace; the port is published on the host's
      # loopback only (below). Set BEHACT_API_TOKEN to require a token.
      - --listen=0.0.0.0:8080
      - --insecure-no-token
      - --brain=brain:50051
      - --actor=actor-a:50052,actor-b:50052
      - --cell-endpoint=cell-a=sim-a:50054,sim-a:50055
      - --cell-endpoint=cell-b=sim-b:50054,sim-b:50055
    environment:
      <<: *db-env
      BEHACT_API_TOKEN: ${BEHACT_API_TOKEN:-}
      BEHACT_GATEWAY_ID: gateway-a
    ports: ["127.0.0.1:8080:8080"]
    depends_on: &gateway-deps
      postgres: { condition: service_healthy }
      sim-a: { condition: service_healthy }
      bridge-a: { condition: service_healthy }
      sim-b: { condition: service_healthy }
      bridge-b: { condition: service_healthy }
      actor-a: { condition: service_healthy }
      actor-b: { condition: service_healthy }
      brain: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "http://127.0.0.1:8080/readyz"]
      <<: *probe
    stop_grace_period: 10s

  gateway-b:
    build: { <<: *build, target: gateway }
    image: localhost/behact-gateway:latest
    command: *gateway-args
    environment:
      <<: *db-env
      BEHACT_API_TOKEN: ${BEHACT_API_TOKEN:-}
      BEHACT_GATEWAY_ID: gateway-b
    ports: ["127.0.0.1:8081:8080"]
    depends_on: *gateway-deps
    healthcheck:
      test: ["CMD", "/opt/behact/bin/behact", "probe", "http://127.0.0.1:8080/readyz"]
      <<: *probe
    stop_grace_period: 10s

volumes:
  postgres-data: {}
