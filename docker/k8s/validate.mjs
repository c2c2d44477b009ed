// Validates every manifest in this folder against the Kubernetes OpenAPI schemas (the
// kubernetes-models package bundles them) and checks the project's own rules:
// - every container has liveness and readiness probes and resource requests;
// - kustomization.yaml lists exactly the manifests of this folder;
// - selectors match their pod labels; every Service selects a workload and its target ports are
//   container ports there; probes and --listen name the container's own ports; every Secret,
//   ConfigMap (and key), PVC, governing Service and HPA target exists;
// - the services' addresses in container args (--brain, --actor, --bridge, --sim, --cell-endpoint)
//   name a Service port that reaches a container of that kind; the actor target is dns:/// on a
//   headless Service; every gateway names every cell StatefulSet through its Service;
// - the database URL (BEHACT_DB_URL) reaches the postgres container with its user, database and
//   password; replicated gateways and brains keep no local --db.
// and the same address, health-check and database rules for ../compose.yaml and ../compose.fleet.yaml.
// Usage: node docker/k8s/validate.mjs   (after `npm ci` in docker/k8s)
import { existsSync, readdirSync, readFileSync } from "node:fs";
import { dirname, join } from "node:path";
import { fileURLToPath } from "node:url";
import yaml from "js-yaml";

const here = dirname(fileURLToPath(import.meta.url));
let failures = 0;
let checked = 0;

function fail(where, message) {
  console.error(`FAIL ${where}: ${message}`);
  failures++;
}

const objects = [];
let kustomization = null;
const files = readdirSync(here).filter((f) => f.endsWith(".yaml")).sort();
for (const file of files) {
  const docs = yaml.loadAll(readFileSync(join(here, file), "utf8")).filter(Boolean);
  for (const doc of docs) {
    const where = `${file} ${doc.kind}/${doc.metadata?.name ?? "?"}`;
    if (doc.kind === "Kustomization") {
      kustomization = { file, doc };
      continue;
    }
    const group = doc.apiVersion.includes("/") ? doc.apiVersion : `v1`;
    let Model;
    try {
      Model = (await import(`kubernetes-models/${group}/${doc.kind}`))[doc.kind];
    } catch (e) {
      fail(where, `no schema for ${doc.apiVersion} ${doc.kind}`);
      continue;
    }
    try {
      new Model(doc).validate();
    } catch (e) {
      fail(where, e.message);
      continue;
    }
    const pod = doc.spec?.template?.spec;
    if (pod) {
      if (!(pod.terminationGracePeriodSeconds > 0)) fail(where, "no terminationGracePeriodSeconds");
      for (const c of pod.containers) {
        if (!c.readinessProbe) fail(where, `container ${c.name} has no readinessProbe`);
        if (!c.livenessProbe) fail(where, `container ${c.name} has no livenessProbe`);
        if (!c.resources?.requests) fail(where, `container ${c.name} has no resource requests`);
      }
    }
    objects.push({ file, where, doc });
    checked++;
  }
}

// ---- Container args: `--flag=value` and `--flag value`, repeatable flags kept in order.
function argValues(args, flag) {
  const values = [];
  const list = args ?? [];
  for (let i = 0; i < list.length; i++) {
    if (list[i] === flag && i + 1 < list.length) values.push(list[++i]);
    else if (list[i].startsWith(`${flag}=`)) values.push(list[i].slice(flag.length + 1));
  }
  return values;
}
function hasFlag(args, flag) {
  return (args ?? []).some((a) => a === flag || a.startsWith(`${flag}=`));
}
function splitHostPort(text) {
  const i = text.lastIndexOf(":");
  if (i <= 0) return null;
  const port = Number(text.slice(i + 1));
  return Number.isInteger(port) && port > 0 && port < 65536 ? { host: text.slice(0, i), port } : null;
}
// --cell-endpoint NAME=BRIDGE_HOST:PORT[,SIM_HOST:PORT]
function parseCellEndpoint(text) {
  const eq = text.indexOf("=");
  if (eq <= 0) return null;
  const [bridge, sim, ...rest] = text.slice(eq + 1).split(",");
  if (rest.length) return null;
  const b = splitHostPort(bridge ?? "");
  const s = sim === undefined ? undefined : splitHostPort(sim);
  if (!b || s === null) return null;
  return { name: text.slice(0, eq), bridge: b, sim: s };
}
// The flags that name another service, and the kind of container (its name) that must answer.
const kServiceFlags = { "--brain": "brain", "--actor": "actor", "--bridge": "bridge", "--sim": "sim" };

// ---- Kubernetes cross-references.
const byKind = (kind) => objects.filter((o) => o.doc.kind === kind);
const find = (kind, ns, name) =>
  objects.find((o) => o.doc.kind === kind && o.doc.metadata.name === name && (o.doc.metadata.namespace ?? "default") === ns);
const nsOf = (doc) => doc.metadata.namespace ?? "default";
const workloads = objects.filter((o) => ["Deployment", "StatefulSet"].includes(o.doc.kind));
const subset = (small, big) => Object.entries(small ?? {}).every(([k, v]) => big?.[k] === v);

if (!kustomization) fail("kustomization.yaml", "missing");
else {
  const listed = kustomization.doc.resources ?? [];
  for (const r of listed) if (!existsSync(join(here, r))) fail(kustomization.file, `lists ${r}, which does not exist`);
  for (const f of files) {
    if (f !== kustomization.file && !listed.includes(f)) fail(kustomization.file, `does not list ${f}`);
  }
}

function containerPortOf(container, port) {
  return (container.ports ?? []).find((p) => (typeof port === "number" ? p.containerPort === port : p.name === port));
}

function checkKeyRef(where, ref, kind) {
  const obj = find(kind, where.ns, ref.name);
  if (!obj) return fail(where.text, `${kind} ${ref.name} does not exist`);
  if (ref.key !== undefined && !(ref.key in { ...obj.doc.data, ...obj.doc.stringData })) {
    fail(where.text, `${kind} ${ref.name} has no key ${ref.key}`);
  }
}

// The value a container's env var gets from a Secret or ConfigMap (stringData/data as written here).
function envValue(ns, container, name) {
  const e = (container.env ?? []).find((v) => v.name === name);
  if (!e) return undefined;
  if (e.value !== undefined) return { value: e.value };
  for (const [kind, key] of [["Secret", "secretKeyRef"], ["ConfigMap", "configMapKeyRef"]]) {
    const ref = e.valueFrom?.[key];
    if (!ref) continue;
    const obj = find(kind, ns, ref.name);
    const data = { ...obj?.doc.data, ...obj?.doc.stringData };
    return { value: data[ref.key], from: `${kind} ${ref.name} key ${ref.key}` };
  }
  return { fieldRef: e.valueFrom?.fieldRef?.fieldPath };
}

for (const { where, doc } of workloads) {
  const ns = nsOf(doc);
  const w = { text: where, ns };
  const pod = doc.spec.template.spec;
  const labels = doc.spec.template.metadata?.labels;
  if (!subset(doc.spec.selector?.matchLabels, labels) || !Object.keys(doc.spec.selector?.matchLabels ?? {}).length) {
    fail(where, "selector.matchLabels is empty or does not match the pod template's labels");
  }
  if (doc.kind === "StatefulSet" && !find("Service", ns, doc.spec.serviceName)) {
    fail(where, `serviceName ${doc.spec.serviceName} names no Service`);
  }
  const claimTemplates = (doc.spec.volumeClaimTemplates ?? []).map((t) => t.metadata.name);
  const volumes = new Set([...(pod.volumes ?? []).map((v) => v.name), ...claimTemplates]);
  for (const v of pod.volumes ?? []) {
    if (v.configMap) {
      checkKeyRef(w, { name: v.configMap.name }, "ConfigMap");
      for (const item of v.configMap.items ?? []) checkKeyRef(w, { name: v.configMap.name, key: item.key }, "ConfigMap");
    }
    if (v.secret) checkKeyRef(w, { name: v.secret.secretName }, "Secret");
    if (v.persistentVolumeClaim && !find("PersistentVolumeClaim", ns, v.persistentVolumeClaim.claimName)) {
      fail(where, `PersistentVolumeClaim ${v.persistentVolumeClaim.claimName} does not exist`);
    }
  }
  for (const c of pod.containers) {
    const cw = `${where} container ${c.name}`;
    for (const m of c.volumeMounts ?? []) if (!volumes.has(m.name)) fail(cw, `mounts ${m.name}, which is no volume of the pod`);
    for (const e of c.env ?? []) {
      if (e.valueFrom?.secretKeyRef) checkKeyRef({ text: cw, ns }, e.valueFrom.secretKeyRef, "Secret");
      if (e.valueFrom?.configMapKeyRef) checkKeyRef({ text: cw, ns }, e.valueFrom.configMapKeyRef, "ConfigMap");
    }
    for (const e of c.envFrom ?? []) {
      if (e.secretRef) checkKeyRef({ text: cw, ns }, { name: e.secretRef.name }, "Secret");
      if (e.configMapRef) checkKeyRef({ text: cw, ns }, { name: e.configMapRef.name }, "ConfigMap");
    }
    for (const [kind, probe] of [["readiness", c.readinessProbe], ["liveness", c.livenessProbe], ["startup", c.startupProbe]]) {
      const port = probe?.grpc?.port ?? probe?.httpGet?.port ?? probe?.tcpSocket?.port;
      if (port !== undefined && !containerPortOf(c, port)) fail(cw, `${kind} probe port ${port} is not a container port`);
    }
    for (const listen of argValues(c.args, "--listen")) {
      const hp = splitHostPort(listen);
      if (!hp || !containerPortOf(c, hp.port)) fail(cw, `--listen ${listen} is not on a container port`);
    }
  }
}

// Service name -> { doc, ports: [{ port, targets: [{ workload, container }] }] }
function serviceTargets(svc) {
  const ns = nsOf(svc.doc);
  const selected = workloads.filter((o) => nsOf(o.doc) === ns && subset(svc.doc.spec.selector, o.doc.spec.template.metadata?.labels));
  return (svc.doc.spec.ports ?? []).map((p) => {
    const target = p.targetPort ?? p.port;
    const targets = [];
    for (const o of selected) {
      for (const c of o.doc.spec.template.spec.containers) if (containerPortOf(c, target)) targets.push({ workload: o, container: c });
    }
    return { port: p.port, target, targets, selected };
  });
}
for (const svc of byKind("Service")) {
  if (!svc.doc.spec.selector) continue;
  const ports = serviceTargets(svc);
  if (!ports.length || !ports[0].selected.length) fail(svc.where, "its selector matches no Deployment or StatefulSet");
  for (const p of ports) {
    if (p.selected.length && !p.targets.length) fail(svc.where, `port ${p.port}: targetPort ${p.target} is no container port of the selected pods`);
  }
}
for (const hpa of byKind("HorizontalPodAutoscaler")) {
  const ref = hpa.doc.spec.scaleTargetRef;
  if (!find(ref.kind, nsOf(hpa.doc), ref.name)) fail(hpa.where, `scaleTargetRef ${ref.kind}/${ref.name} does not exist`);
}

// A host as a pod of namespace ns writes it: NAME, NAME.NS, NAME.NS.svc, NAME.NS.svc.cluster.local.
function resolveService(ns, host) {
  const parts = host.split(".");
  const [name, svcNs = ns, ...rest] = parts;
  const suffix = rest.join(".");
  if (!["", "svc", "svc.cluster.local"].includes(suffix)) return null;
  return find("Service", svcNs, name) ?? null;
}
// Checks that ns's HOST:PORT reaches a container named `kind`; returns the Service and its workloads.
function checkAddress(where, ns, address, kind) {
  const hp = splitHostPort(address);
  if (!hp) return fail(where, `${address}: expected HOST:PORT`), null;
  const svc = resolveService(ns, hp.host);
  if (!svc) return fail(where, `${address}: ${hp.host} is no Service of namespace ${ns}`), null;
  const port = serviceTargets(svc).find((p) => p.port === hp.port);
  if (!port) return fail(where, `${address}: Service ${svc.doc.metadata.name} has no port ${hp.port}`), null;
  if (!port.targets.some((t) => t.container.name === kind)) {
    fail(where, `${address}: Service ${svc.doc.metadata.name} port ${hp.port} reaches no ${kind} container`);
  }
  return { svc, workloads: port.targets.map((t) => t.workload) };
}

const cells = workloads.filter((o) => o.doc.kind === "StatefulSet" && o.doc.spec.template.spec.containers.some((c) => c.name === "bridge"));
for (const { where, doc } of workloads) {
  const ns = nsOf(doc);
  for (const c of doc.spec.template.spec.containers) {
    const cw = `${where} container ${c.name}`;
    for (const [flag, kind] of Object.entries(kServiceFlags)) {
      for (const value of argValues(c.args, flag)) {
        if (flag === "--actor") {
          if (!value.startsWith("dns:///")) {
            fail(cw, `--actor ${value}: expected dns:///<headless Service>:PORT, so that calls spread over every replica`);
            continue;
          }
          const target = checkAddress(cw, ns, value.slice("dns:///".length), kind);
          if (target && target.svc.doc.spec.clusterIP !== "None") {
            fail(cw, `--actor ${value}: Service ${target.svc.doc.metadata.name} is not headless (clusterIP: None)`);
          }
        } else {
          for (const address of value.split(",")) checkAddress(cw, ns, address, kind);
        }
      }
    }
    const endpoints = argValues(c.args, "--cell-endpoint");
    const named = new Map();
    for (const value of endpoints) {
      const e = parseCellEndpoint(value);
      if (!e) {
        fail(cw, `--cell-endpoint ${value}: expected NAME=BRIDGE_HOST:PORT[,SIM_HOST:PORT]`);
        continue;
      }
      if (named.has(e.name)) fail(cw, `--cell-endpoint names cell ${e.name} twice`);
      const bridge = checkAddress(cw, ns, `${e.bridge.host}:${e.bridge.port}`, "bridge");
      if (e.sim) checkAddress(cw, ns, `${e.sim.host}:${e.sim.port}`, "sim");
      named.set(e.name, bridge);
    }
    if (c.name === "gateway" && endpoints.length) {
      if (hasFlag(c.args, "--bridge") || hasFlag(c.args, "--sim")) fail(cw, "--cell-endpoint and --bridge/--sim together");
      for (const cell of cells.filter((o) => nsOf(o.doc) === ns)) {
        const name = cell.doc.metadata.name;
        const bridge = named.get(name);
        if (!bridge) fail(cw, `no --cell-endpoint ${name}=... for StatefulSet ${name}`);
        else if (!bridge.workloads.includes(cell)) fail(cw, `--cell-endpoint ${name}: its bridge address does not reach StatefulSet ${name}`);
        else if (bridge.svc.doc.metadata.name !== cell.doc.spec.serviceName) {
          fail(cw, `--cell-endpoint ${name}: expected StatefulSet ${name}'s Service ${cell.doc.spec.serviceName}`);
        }
      }
    }
    // The shared database: replicas share PostgreSQL, never a file of their own.
    const dbUrl = argValues(c.args, "--db-url")[0] ?? envValue(ns, c, "BEHACT_DB_URL")?.value;
    const replicated = (doc.spec.replicas ?? 1) > 1;
    if (["gateway", "brain"].includes(c.name) && replicated) {
      if (!dbUrl) fail(cw, `${doc.spec.replicas} replicas without a shared database (BEHACT_DB_URL or --db-url)`);
      if (hasFlag(c.args, "--db")) fail(cw, "--db (a local SQLite file) in a replicated workload");
    }
    if (c.name === "gateway" && replicated && envValue(ns, c, "BEHACT_GATEWAY_ID")?.fieldRef !== "metadata.name" && !hasFlag(c.args, "--gateway-id")) {
      fail(cw, "replicas need distinct gateway ids: BEHACT_GATEWAY_ID from fieldRef metadata.name");
    }
    if (dbUrl !== undefined) checkDbUrl(cw, dbUrl, (host, port) => {
      const target = checkAddress(cw, ns, `${host}:${port}`, "postgres");
      const t = target && serviceTargets(target.svc).find((p) => p.port === port)?.targets.find((x) => x.container.name === "postgres");
      return t && { env: (name) => envValue(nsOf(t.workload.doc), t.container, name)?.value };
    });
  }
}

// URL -> the postgres container's POSTGRES_USER, POSTGRES_DB and POSTGRES_PASSWORD must agree.
function checkDbUrl(where, text, resolve) {
  let url;
  try {
    url = new URL(text);
  } catch {
    return fail(where, `database URL ${text} does not parse`);
  }
  if (!["postgresql:", "postgres:"].includes(url.protocol)) return fail(where, `database URL scheme ${url.protocol} is not postgresql:`);
  const port = Number(url.port || 5432);
  const server = resolve(url.hostname, port);
  if (!server) return;
  const expect = {
    user: [decodeURIComponent(url.username), server.env("POSTGRES_USER") ?? "behact"],
    database: [decodeURIComponent(url.pathname.slice(1)), server.env("POSTGRES_DB") ?? "behact"],
    password: [decodeURIComponent(url.password), server.env("POSTGRES_PASSWORD")],
  };
  for (const [what, [got, want]] of Object.entries(expect)) {
    if (got !== want) fail(where, `database URL's ${what} differs from the postgres container's`);
  }
}

console.log(`k8s manifests: ${checked} objects checked, ${failures} failures`);

// ---- Compose files: the same rules for addresses, health checks and the database.
// ${VAR}, ${VAR:-default}, ${VAR-default} interpolated with their defaults (the checks must not
// depend on the caller's environment).
function interpolate(value) {
  if (typeof value === "string") return value.replace(/\$\{([A-Za-z_][A-Za-z0-9_]*)(?::?-([^}]*))?\}/g, (_, _name, def) => def ?? "");
  if (Array.isArray(value)) return value.map(interpolate);
  if (value && typeof value === "object") return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, interpolate(v)]));
  return value;
}
let composeFailuresBefore = failures;
let composeServices = 0;
for (const name of ["compose.yaml", "compose.fleet.yaml"]) {
  const path = join(here, "..", name);
  if (!existsSync(path)) continue;
  const compose = interpolate(yaml.load(readFileSync(path, "utf8")));
  const services = compose.services ?? {};
  const kindOf = (s) => services[s]?.build?.target ?? /behact-([a-z]+)/.exec(services[s]?.image ?? "")?.[1];
  const netns = (s) => /^service:(.+)$/.exec(services[s]?.network_mode ?? "")?.[1] ?? s;
  const env = (s) => {
    const e = services[s]?.environment ?? {};
    return Array.isArray(e) ? Object.fromEntries(e.map((kv) => [kv.split("=")[0], kv.slice(kv.indexOf("=") + 1)])) : e;
  };
  const listenPort = (s) => splitHostPort(argValues(services[s].command, "--listen")[0] ?? "")?.port;
  // HOST:PORT as a service on the compose network sees it: a service, or one sharing its namespace.
  const reach = (where, address, kind) => {
    const hp = splitHostPort(address);
    if (!hp) return fail(where, `${address}: expected HOST:PORT`), null;
    if (!services[hp.host] || netns(hp.host) !== hp.host) return fail(where, `${address}: ${hp.host} is no service with its own network`), null;
    const server = Object.keys(services).find((s) => netns(s) === hp.host && listenPort(s) === hp.port);
    if (!server) return fail(where, `${address}: nothing in ${hp.host}'s network listens on ${hp.port}`), null;
    if (kindOf(server) !== kind) fail(where, `${address}: reaches ${server}, a ${kindOf(server)} service; expected a ${kind}`);
    return server;
  };
  const published = new Map();
  const bridges = Object.keys(services).filter((s) => kindOf(s) === "bridge");
  for (const [s, svc] of Object.entries(services)) {
    const where = `${name} ${s}`;
    composeServices++;
    if (!svc.healthcheck?.test) fail(where, "no healthcheck");
    if (!svc.stop_grace_period) fail(where, "no stop_grace_period");
    const probePort = /^(?:grpc|http):\/\/[^/:]+:(\d+)/.exec((svc.healthcheck?.test ?? []).find((t) => /^(grpc|http):/.test(t)) ?? "")?.[1];
    if (probePort && Number(probePort) !== listenPort(s)) fail(where, `healthcheck probes port ${probePort}, --listen is on ${listenPort(s)}`);
    const mode = svc.network_mode;
    if (mode?.startsWith("service:") && !services[netns(s)]) fail(where, `network_mode ${mode} names no service`);
    if (mode?.startsWith("service:") && !svc.depends_on?.[netns(s)]) fail(where, `shares ${netns(s)}'s network but does not depend on it`);
    for (const [dep, cond] of Object.entries(svc.depends_on ?? {})) {
      if (!services[dep]) fail(where, `depends_on ${dep}, which is no service`);
      else if (cond?.condition === "service_healthy" && !services[dep].healthcheck) fail(where, `waits for ${dep} to be healthy; it has no healthcheck`);
    }
    for (const p of svc.ports ?? []) {
      const hostSide = String(p).split(":").slice(0, -1).join(":");
      if (!hostSide.startsWith("127.0.0.1:")) fail(where, `port ${p} is not published on 127.0.0.1 only`);
      if (published.has(hostSide)) fail(where, `port ${hostSide} is also published by ${published.get(hostSide)}`);
      published.set(hostSide, s);
    }
    for (const [flag, kind] of Object.entries(kServiceFlags)) {
      for (const value of argValues(svc.command, flag)) for (const address of value.split(",")) reach(where, address, kind);
    }
    const cellsNamed = new Set();
    for (const value of argValues(svc.command, "--cell-endpoint")) {
      const e = parseCellEndpoint(value);
      if (!e) {
        fail(where, `--cell-endpoint ${value}: expected NAME=BRIDGE_HOST:PORT[,SIM_HOST:PORT]`);
        continue;
      }
      if (cellsNamed.has(e.name)) fail(where, `--cell-endpoint names cell ${e.name} twice`);
      const bridge = reach(where, `${e.bridge.host}:${e.bridge.port}`, "bridge");
      if (e.sim) reach(where, `${e.sim.host}:${e.sim.port}`, "sim");
      cellsNamed.add(e.name);
      if (bridge) cellsNamed.add(bridge);
    }
    if (kindOf(s) === "gateway" && cellsNamed.size) {
      for (const b of bridges) if (!cellsNamed.has(b)) fail(where, `no --cell-endpoint reaches ${b}`);
    }
    const dbUrl = argValues(svc.command, "--db-url")[0] ?? env(s).BEHACT_DB_URL;
    if (dbUrl !== undefined) {
      if (hasFlag(svc.command, "--db")) fail(where, "--db together with a database URL");
      checkDbUrl(where, dbUrl, (host, port) => {
        if (kindOf(host) !== "postgres") return fail(where, `database URL host ${host} is no postgres service`), null;
        const pgPort = Number(env(host).PGPORT ?? 5432);
        if (pgPort !== port) return fail(where, `database URL port ${port}, postgres listens on ${pgPort}`), null;
        if (!svc.depends_on?.[host]) fail(where, `uses the database on ${host} but does not depend on it`);
        return { env: (n) => env(host)[n] };
      });
    }
  }
}
console.log(`compose files: ${composeServices} services checked, ${failures - composeFailuresBefore} failures`);
process.exit(failures ? 1 : 0);
