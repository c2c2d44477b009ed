// Validates every manifest in this folder against the Kubernetes OpenAPI schemas (the
// kubernetes-models package bundles them) and checks the project's own rules: every
// container has liveness and readiness probes and resource requests.
// Usage: node docker/k8s/validate.mjs   (after `npm ci` in docker/k8s)
import { readdirSync, readFileSync } from "node:fs";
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

for (const file of readdirSync(here).filter((f) => f.endsWith(".yaml")).sort()) {
  const docs = yaml.loadAll(readFileSync(join(here, file), "utf8")).filter(Boolean);
  for (const doc of docs) {
    const where = `${file} ${doc.kind}/${doc.metadata?.name ?? "?"}`;
    if (doc.kind === "Kustomization") continue;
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
    checked++;
  }
}
console.log(`k8s manifests: ${checked} objects checked, ${failures} failures`);
process.exit(failures ? 1 : 0);
