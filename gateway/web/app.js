// BehAct web client: plain JS, no build step. Talks to the gateway's REST API; follows a
// job through its server-sent events (read with fetch so the bearer token can be sent).
'use strict';

const $ = (id) => document.getElementById(id);
const state = { jobId: null, abort: null, pendingKey: null, pending: null };
// succeeded: executed and verified by the sim's check; executed: every step ran, nothing
// could verify it; failed (verification_failed when the check says the task is not done).
const TERMINAL = ['succeeded', 'executed', 'failed', 'cancelled'];

// The token goes only to the page's own origin: every call is a relative path, and a URL
// that resolves elsewhere is refused here rather than sent with the token.
function sameOrigin(path) {
  return new URL(path, location.href).origin === location.origin;
}

function headers(path, json) {
  if (!sameOrigin(path)) throw new Error('refusing to send the token to another origin: ' + path);
  const h = {};
  const token = $('token').value.trim();
  if (token) h['Authorization'] = 'Bearer ' + token;
  if (json) h['Content-Type'] = 'application/json';
  return h;
}

async function api(method, path, body) {
  const res = await fetch(path, { method, headers: headers(path, body !== undefined), credentials: 'same-origin',
                                  body: body === undefined ? undefined : JSON.stringify(body) });
  let data = null;
  try { data = await res.json(); } catch (e) { data = null; }
  if (!res.ok) {
    const msg = data && data.error ? data.error.code + ': ' + data.error.message : res.status + ' ' + res.statusText;
    const err = new Error(msg);
    err.candidates = data && data.error && Array.isArray(data.error.candidates) ? data.error.candidates : [];
    throw err;
  }
  return data;
}

function setBanner(cls, text, candidates) {
  const b = $('banner');
  b.className = 'banner ' + cls;
  b.textContent = text;
  // "Did you mean": each candidate fills the command box and plans it, so the user picks.
  if (candidates && candidates.length) {
    const p = document.createElement('div');
    p.className = 'candidates';
    p.appendChild(document.createTextNode('Did you mean: '));
    for (const c of candidates) {
      const btn = document.createElement('button');
      btn.type = 'button';
      btn.textContent = c;
      btn.onclick = () => { $('command').value = c; planOnly(c); };
      p.appendChild(btn);
    }
    b.appendChild(p);
  }
}

function renderPlan(behaviors, planner) {
  const ol = $('plan');
  ol.innerHTML = '';
  for (const b of behaviors || []) {
    const li = document.createElement('li');
    li.textContent = b;
    ol.appendChild(li);
  }
  $('planner').textContent = planner ? '(' + planner + ')' : '';
}

function fmtAction(a) {
  if (!a) return '';
  const v = a.voxel ? 'voxel ' + a.voxel.join(',') : '';
  const r = a.rotation ? ' rot ' + a.rotation.join(',') : '';
  return v + r + (a.suction_on ? ' suction on' : ' suction off') + (a.source ? ' [' + a.source + ']' : '');
}

function renderJob(job) {
  renderPlan(job.behaviors, job.planner);
  const tbody = $('steps').querySelector('tbody');
  tbody.innerHTML = '';
  (job.steps || []).forEach((s, i) => {
    const tr = document.createElement('tr');
    const total = s.timings_ms && s.timings_ms.total !== undefined ? s.timings_ms.total.toFixed(1) : '';
    const cells = [String(i + 1), s.behavior, s.status, fmtAction(s.action), total, s.error ? s.error.message : ''];
    cells.forEach((text, k) => {
      const td = document.createElement('td');
      td.textContent = text;
      if (k === 2) td.className = 'status ' + s.status;
      if (k === 5) td.className = 'err';
      tr.appendChild(td);
    });
    tbody.appendChild(tr);
  });
  let text = job.status + ': ' + job.text;
  if (job.error) text += ' \u2014 ' + job.error.message;
  if (job.check && job.check.success !== undefined) {
    text += job.check.success ? ' \u2014 task check: success' : ' \u2014 task check: not done (' + job.check.reason + ')';
  } else if (job.status === 'executed') {
    text += job.check && job.check.error ? ' \u2014 not verified: ' + job.check.error : ' \u2014 not verified (no sim check)';
  }
  const candidates = job.plan && Array.isArray(job.plan.candidates) ? job.plan.candidates : [];
  setBanner(job.status, text, candidates);
  renderPending(job);
  const terminal = TERMINAL.includes(job.status);
  $('run-btn').disabled = !terminal;
  if (terminal) loadRecent();
}

// Reads the job's event stream; falls back to polling when streaming fails.
async function follow(id) {
  if (state.abort) state.abort.abort();
  const ctrl = new AbortController();
  state.abort = ctrl;
  state.jobId = id;
  try {
    const path = '/v1/commands/' + encodeURIComponent(id) + '/events';
    const res = await fetch(path, { headers: headers(path, false), signal: ctrl.signal });
    if (!res.ok || !res.body) throw new Error('no stream');
    const reader = res.body.getReader();
    const decoder = new TextDecoder();
    let buf = '';
    for (;;) {
      const { value, done } = await reader.read();
      if (done) break;
      buf += decoder.decode(value, { stream: true });
      let sep;
      while ((sep = buf.indexOf('\n\n')) >= 0) {
        const block = buf.slice(0, sep);
        buf = buf.slice(sep + 2);
        let event = 'message', data = '';
        for (const line of block.split('\n')) {
          if (line.startsWith('event: ')) event = line.slice(7);
          else if (line.startsWith('data: ')) data += line.slice(6);
        }
        if (event === 'job' && data) renderJob(JSON.parse(data));
      }
    }
  } catch (e) {
    if (ctrl.signal.aborted) return;
    for (let i = 0; i < 1200 && state.jobId === id; i++) {
      const job = await api('GET', '/v1/commands/' + encodeURIComponent(id));
      renderJob(job);
      if (TERMINAL.includes(job.status)) return;
      await new Promise((r) => setTimeout(r, 500));
    }
  }
}

// A supervised job waiting for the operator: the pending observation with the proposed tool
// position marked, and the decision buttons. One image load per pending step.
function renderPending(job) {
  const panel = $('operator');
  const p = job.status === 'awaiting_operator' ? job.pending : null;
  if (!p) {
    panel.hidden = true;
    state.pending = null;
    state.pendingKey = null;
    return;
  }
  panel.hidden = false;
  state.pending = { id: job.id, step: p.step, proposed: p.proposed };
  $('op-step').textContent = String(p.step);
  $('op-behavior').textContent = '"' + p.behavior + '"';
  const c = p.proposed.confidence || {};
  const pct = (x) => (x === undefined ? '?' : Math.round(x * 100) + '%');
  $('op-info').textContent = 'proposed: ' + fmtAction(p.proposed) + ' \u2014 confidence translation ' +
      pct(c.translation) + ', rotation ' + pct(c.rotation) + ', suction ' + pct(c.suction) +
      ' \u2014 decide by ' + new Date(p.deadline_ms).toLocaleTimeString();
  $('op-msg').textContent = p.refused ? 'refused: ' + p.refused.reason : '';
  const key = job.id + '/' + p.step;
  if (state.pendingKey === key) return;
  state.pendingKey = key;
  panel.dataset.step = '';
  $('op-yaw').value = '';
  $('op-suction').value = '';
  $('op-marker').hidden = true;
  loadPendingImage(job.id, p.step, p.proposed.pixel, key);
}

async function loadPendingImage(id, step, pixel, key) {
  const path = '/v1/commands/' + encodeURIComponent(id) + '/steps/' + step + '/observation.png';
  try {
    const res = await fetch(path, { headers: headers(path, false), cache: 'no-store' });
    if (!res.ok || state.pendingKey !== key) return;
    const img = $('op-image');
    const old = img.src;
    img.onload = () => {
      placeMarker(pixel);
      $('operator').dataset.step = String(step);  // the image is ready for a click
    };
    img.src = URL.createObjectURL(await res.blob());
    if (old.startsWith('blob:')) URL.revokeObjectURL(old);
  } catch (e) {
    $('op-msg').textContent = 'no observation image: ' + e.message;
  }
}

function placeMarker(pixel) {
  const img = $('op-image'), marker = $('op-marker');
  if (!pixel || !img.naturalWidth) { marker.hidden = true; return; }
  const sx = img.clientWidth / img.naturalWidth, sy = img.clientHeight / img.naturalHeight;
  marker.style.left = ((pixel[0] + 0.5) * sx) + 'px';
  marker.style.top = ((pixel[1] + 0.5) * sy) + 'px';
  marker.hidden = false;
}

async function decide(body) {
  const p = state.pending;
  if (!p) return;
  $('op-msg').textContent = 'sending\u2026';
  try {
    const path = '/v1/commands/' + encodeURIComponent(p.id) + '/steps/' + p.step + '/decision';
    const out = await api('POST', path, body);
    $('op-msg').textContent = out.decision.verdict === 'submitted' ? 'sent; waiting for the gateway running it' : '';
  } catch (e) {
    $('op-msg').textContent = e.message;
  }
}

// A click on the image substitutes that pixel, with the yaw and suction controls when set.
function substitutePixel(ev) {
  const p = state.pending;
  const img = $('op-image');
  if (!p || !img.naturalWidth) return;
  const rect = img.getBoundingClientRect();
  const u = Math.floor((ev.clientX - rect.left) * img.naturalWidth / rect.width);
  const v = Math.floor((ev.clientY - rect.top) * img.naturalHeight / rect.height);
  const body = { substitute: { pixel: [u, v] } };
  const yaw = $('op-yaw').value.trim();
  if (yaw !== '') {
    const r = p.proposed.rotation || [0, 0, 0];
    body.rotation = [r[0], r[1], parseInt(yaw, 10)];
  }
  if ($('op-suction').value) body.suction_on = $('op-suction').value === 'on';
  decide(body);
}

async function run(text) {
  if (!text) { setBanner('failed', 'Type a command first.'); return; }
  $('run-btn').disabled = true;
  setBanner('queued', 'sending: ' + text);
  try {
    const body = { text, dry_run: false };
    if ($('source').value) body.action_source = $('source').value;
    if ($('cell').value) body.cell = $('cell').value;
    if ($('supervised').checked) body.supervised = true;
    const { id } = await api('POST', '/v1/commands', body);
    await follow(id);
  } catch (e) {
    setBanner('failed', e.message);
    $('run-btn').disabled = false;
  }
}

async function planOnly(text) {
  if (!text) { setBanner('failed', 'Type a command first.'); return; }
  try {
    const plan = await api('POST', '/v1/plan', { text });
    renderPlan(plan.behaviors, plan.planner);
    setBanner('idle', 'plan for "' + text + '": ' + plan.behaviors.join(' \u2192 '));
  } catch (e) {
    setBanner('failed', e.message, e.candidates);
  }
}

async function refreshCamera() {
  try {
    // The chosen cell's camera; with "any free cell", the gateway's first one.
    const path = '/v1/camera/latest.png' + ($('cell').value ? '?cell=' + encodeURIComponent($('cell').value) : '');
    const res = await fetch(path, { headers: headers(path, false), cache: 'no-store' });
    if (res.ok) {
      const blob = await res.blob();
      const img = $('camera');
      const old = img.src;
      img.src = URL.createObjectURL(blob);
      if (old.startsWith('blob:')) URL.revokeObjectURL(old);
      $('camera-info').textContent = '(' + (res.headers.get('X-Camera-Name') || 'camera') + ')';
    } else {
      $('camera-info').textContent = '(no image: ' + res.status + ')';
    }
  } catch (e) {
    $('camera-info').textContent = '(no image)';
  }
  setTimeout(refreshCamera, 500);
}

async function loadRecent() {
  try {
    const { commands } = await api('GET', '/v1/commands?limit=8');
    const ul = $('recent');
    ul.innerHTML = '';
    for (const c of commands) {
      const li = document.createElement('li');
      const a = document.createElement('a');
      a.textContent = c.text;
      a.onclick = () => follow(c.id);
      li.appendChild(a);
      li.appendChild(document.createTextNode(' \u2014 ' + c.status));
      ul.appendChild(li);
    }
  } catch (e) { /* the list is optional */ }
}

// The registry's cells and their state, every 2 s; the cell menu keeps the user's choice.
async function loadCells() {
  try {
    const { cells } = await api('GET', '/v1/cells');
    const ul = $('cells');
    ul.innerHTML = '';
    const select = $('cell');
    const chosen = select.value;
    const names = cells.map((c) => c.name);
    for (const option of Array.from(select.options)) {
      if (option.value && !names.includes(option.value)) option.remove();
    }
    for (const c of cells) {
      const li = document.createElement('li');
      li.textContent = c.name + ' \u2014 ' + c.state + (c.job ? ' (' + c.job + ' on ' + c.gateway + ')' : '') +
          (c.error ? ': ' + c.error : '');
      li.className = 'cell-' + c.state;
      ul.appendChild(li);
      if (!Array.from(select.options).some((o) => o.value === c.name)) {
        const option = document.createElement('option');
        option.value = c.name;
        option.textContent = 'cell ' + c.name;
        select.appendChild(option);
      }
    }
    select.value = chosen;
  } catch (e) { /* the list is optional */ }
  setTimeout(loadCells, 2000);
}

function setupSpeech() {
  const Recognition = window.SpeechRecognition || window.webkitSpeechRecognition;
  if (!Recognition) return;  // no speech recognition in this browser: typing only
  const mic = $('mic');
  mic.hidden = false;
  const rec = new Recognition();
  rec.lang = 'en-US';
  rec.interimResults = false;
  rec.onresult = (ev) => {
    const text = ev.results[0][0].transcript;
    $('command').value = text;
    run(text);
  };
  rec.onend = () => mic.classList.remove('listening');
  rec.onerror = (ev) => setBanner('failed', 'speech: ' + ev.error);
  mic.onclick = () => { mic.classList.add('listening'); rec.start(); };
}

function init() {
  $('token').value = localStorage.getItem('behact_token') || '';
  $('token').onchange = () => localStorage.setItem('behact_token', $('token').value.trim());
  $('command-form').onsubmit = (ev) => { ev.preventDefault(); run($('command').value.trim()); };
  $('plan-btn').onclick = () => planOnly($('command').value.trim());
  $('op-accept').onclick = () => decide({ accept: true });
  $('op-expert').onclick = () => decide({ expert: true });
  $('op-image').onclick = substitutePixel;
  setupSpeech();
  refreshCamera();
  loadRecent();
  loadCells();
  // ?command=...[&source=expert] only fills the form: a link (from any site) never moves the
  // arm; the user reads the command and presses Run.
  const params = new URLSearchParams(location.search);
  if (['actor', 'expert'].includes(params.get('source'))) $('source').value = params.get('source');
  if (params.get('command')) {
    $('command').value = params.get('command');
    setBanner('idle', 'Press Run to run this command.');
  }
}

init();
