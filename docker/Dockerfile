# syntax=docker/dockerfile:1
# One image per service from one multi-stage build:
#   builder  - Debian's -dev packages, the whole project built with Ninja
#   runtime  - only the shared libraries the binaries load (found with ldd + dpkg -S in the builder),
#              the binaries, configs and models; runs as an unprivileged user
#   <service> targets (gateway, brain, actor, bridge, sim) set the entrypoint, port and health check.
#   postgres - Debian's PostgreSQL server, the job and knowledge database of the fleet layout
#              (docker/compose.fleet.yaml, docker/k8s); independent of the builder.
# Build: podman build -f docker/Dockerfile --target gateway -t behact-gateway .

ARG DEBIAN_IMAGE=docker.io/library/debian:bookworm-slim

FROM ${DEBIAN_IMAGE} AS builder
ENV DEBIAN_FRONTEND=noninteractive
WORKDIR /src
COPY scripts/install-deps scripts/install-deps
RUN scripts/install-deps && rm -rf /var/lib/apt/lists/*
COPY . .
# CCACHE_DIR may be a build-time volume (scripts/container-smoke mounts one); without it the cache
# is simply empty and the build is a plain one.
ENV CCACHE_DIR=/ccache CCACHE_BASEDIR=/src CCACHE_NOHASHDIR=1
RUN rm -rf build && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release \
 && cmake --build build -j"$(nproc)" --target behact behact-gateway behact-brain behact-actor behact-bridge behact-sim
# The runtime packages: every shared library the binaries load, mapped back to its Debian package.
# With merged /usr, ldd may name /lib/... where dpkg recorded /usr/lib/... (or the reverse), so
# each path is tried in both spellings and resolved; a library no package owns stops the build.
RUN mkdir -p /out/bin \
 && for b in behact behact-gateway behact-brain behact-actor behact-bridge behact-sim; do cp build/bin/$b /out/bin/; done \
 && for lib in $(ldd /out/bin/* | awk '/=> \//{print $3}' | sort -u); do \
      owner=$(dpkg -S "$lib" 2>/dev/null || dpkg -S "/usr$lib" 2>/dev/null || dpkg -S "${lib#/usr}" 2>/dev/null \
              || dpkg -S "$(readlink -f "$lib")" 2>/dev/null || dpkg -S "/usr$(readlink -f "$lib")" 2>/dev/null) \
        || { echo "no Debian package owns $lib" >&2; exit 1; }; \
      echo "${owner%%:*}" >> /tmp/owners.txt; \
    done \
 && sort -u /tmp/owners.txt > /out/runtime-packages.txt \
 && test -s /out/runtime-packages.txt \
 && echo "runtime packages: $(wc -l < /out/runtime-packages.txt)"

FROM ${DEBIAN_IMAGE} AS runtime
ENV DEBIAN_FRONTEND=noninteractive
COPY --from=builder /out/runtime-packages.txt /tmp/runtime-packages.txt
RUN apt-get update -qq \
 && xargs -a /tmp/runtime-packages.txt apt-get install -y -qq --no-install-recommends \
 && apt-get install -y -qq --no-install-recommends libopenblas0-pthread ca-certificates \
 && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages.txt \
 && useradd --system --uid 10001 --home-dir /var/lib/behact --create-home behact
COPY --from=builder /out/bin/ /opt/behact/bin/
COPY configs/ /opt/behact/configs/
COPY models/ /opt/behact/models/
COPY gateway/web/ /opt/behact/gateway/web/
COPY docker/cyclonedds.xml /opt/behact/docker/cyclonedds.xml
ENV BEHACT_ROOT=/opt/behact PATH=/opt/behact/bin:$PATH OPENBLAS_NUM_THREADS=1 \
    CYCLONEDDS_URI=file:///opt/behact/docker/cyclonedds.xml
WORKDIR /opt/behact
USER behact
STOPSIGNAL SIGTERM

FROM runtime AS gateway
EXPOSE 8080
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD ["/opt/behact/bin/behact", "probe", "http://127.0.0.1:8080/healthz"]
ENTRYPOINT ["/opt/behact/bin/behact-gateway"]

FROM runtime AS brain
EXPOSE 50051
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD ["/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50051"]
ENTRYPOINT ["/opt/behact/bin/behact-brain"]

FROM runtime AS actor
EXPOSE 50052 9102
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD ["/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50052"]
ENTRYPOINT ["/opt/behact/bin/behact-actor"]

FROM runtime AS bridge
EXPOSE 50054
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD ["/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50054"]
ENTRYPOINT ["/opt/behact/bin/behact-bridge"]

FROM runtime AS sim
EXPOSE 50055
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD ["/opt/behact/bin/behact", "probe", "grpc://127.0.0.1:50055"]
ENTRYPOINT ["/opt/behact/bin/behact-sim"]

# PostgreSQL from Debian's packages. The postgres user has a fixed uid/gid (999) so that Kubernetes
# can check runAsNonRoot and give the volume to that group (fsGroup). Debian's default cluster is not
# created; docker/postgres-entrypoint.sh makes one in $PGDATA on first start, a subfolder of the
# volume (a fresh volume may hold lost+found, which initdb refuses).
FROM ${DEBIAN_IMAGE} AS postgres
ENV DEBIAN_FRONTEND=noninteractive
RUN groupadd --system --gid 999 postgres \
 && useradd --system --uid 999 --gid postgres --home-dir /var/lib/postgresql --shell /bin/bash postgres \
 && apt-get update -qq \
 && apt-get install -y -qq --no-install-recommends postgresql-common \
 && sed -ri 's/^#?[[:space:]]*create_main_cluster[[:space:]]*=.*/create_main_cluster = false/' \
      /etc/postgresql-common/createcluster.conf \
 && apt-get install -y -qq --no-install-recommends postgresql \
 && rm -rf /var/lib/apt/lists/* \
 && bindir="$(ls -d /usr/lib/postgresql/*/bin | sort -V | tail -n 1)" \
 && for tool in initdb postgres pg_isready psql; do ln -sf "$bindir/$tool" /usr/local/bin/$tool; done \
 && install -d -o postgres -g postgres -m 0700 /var/lib/postgresql/data \
 && install -d -o postgres -g postgres -m 2775 /var/run/postgresql
COPY --chmod=0755 docker/postgres-entrypoint.sh /usr/local/bin/postgres-entrypoint
ENV PGDATA=/var/lib/postgresql/data/pgdata PGPORT=5432 POSTGRES_USER=behact POSTGRES_DB=behact
VOLUME /var/lib/postgresql/data
WORKDIR /var/lib/postgresql
USER postgres
EXPOSE 5432
# pg_isready asks the server whether it accepts connections without logging in; it reads $PGPORT.
HEALTHCHECK --interval=5s --timeout=3s --retries=12 CMD ["pg_isready", "-q", "-h", "127.0.0.1"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/postgres-entrypoint"]
