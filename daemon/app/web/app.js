// The live view: one EventSource on /api/events (the service's subscription, relayed by
// flexctl web), four strip charts redrawn at the display's frame rate when new samples came,
// and the controls, which POST to /api/* with the token and the X-Flexctl header.
'use strict';

const WINDOW_S = 30;            // strip chart window [s]
const TOKEN_KEY = 'flexctl-token';

// What the browser test reads: redraw count, the newest values drawn, events seen.
window.flexctl = { redraws: 0, events: 0, latest: null, state: null, limits: null, trail: [] };

function token() { return localStorage.getItem(TOKEN_KEY) || ''; }
function setTokenState() {
  document.getElementById('token-state').textContent = token() ? 'token set' : 'no token';
}
// A token given once in the address (#token=...) is kept and removed from the address bar.
(function takeTokenFromHash() {
  const m = /token=([0-9a-f]+)/.exec(location.hash);
  if (m) {
    localStorage.setItem(TOKEN_KEY, m[1]);
    history.replaceState(null, '', location.pathname);
  }
})();
setTokenState();

function lineDataset(label, color, dashed) {
  return {
    label, data: [], borderColor: color, backgroundColor: color, borderWidth: dashed ? 1 : 1.5,
    borderDash: dashed ? [6, 4] : [], pointRadius: 0, spanGaps: true, parsing: false,
    normalized: true,
  };
}

function makeChart(id, datasets, yRange) {
  return new Chart(document.getElementById(id), {
    type: 'line',
    data: { datasets },
    options: {
      animation: false, parsing: false, normalized: true, responsive: true,
      maintainAspectRatio: false,
      plugins: { legend: { display: true, labels: { boxWidth: 12 } }, tooltip: { enabled: false } },
      scales: {
        x: { type: 'linear', min: 0, max: WINDOW_S, ticks: { maxRotation: 0 },
             title: { display: true, text: 't [s]' } },
        y: { type: 'linear', min: yRange[0], max: yRange[1], ticks: { maxRotation: 0 } },
      },
    },
  });
}

// The vibration chart's right axis: the simulated rig's true tip deflection, which hardware
// does not measure (its dataset stays hidden there).
const TIP_RANGE_MM = [-10, 10];
const charts = {
  theta: makeChart('c-theta', [lineDataset('theta', '#1565c0'),
                               lineDataset('setpoint', '#e65100', true)], [-10, 60]),
  vib: makeChart('c-vib', [lineDataset('vibration', '#6a1b9a'),
                           Object.assign(lineDataset('tip (sim) [mm]', '#8d6e63', true),
                                         { yAxisID: 'tip', hidden: true })], [-1, 1]),
  vm: makeChart('c-vm', [lineDataset('v_m', '#2e7d32'), lineDataset('+limit', '#b71c1c', true),
                         lineDataset('-limit', '#b71c1c', true)], [-30, 30]),
  vp: makeChart('c-vp', [lineDataset('v_p', '#00838f'), lineDataset('+limit', '#b71c1c', true),
                         lineDataset('-limit', '#b71c1c', true)], [-220, 220]),
};
charts.vib.options.scales.tip = {
  type: 'linear', position: 'right', display: 'auto', min: TIP_RANGE_MM[0], max: TIP_RANGE_MM[1],
  grid: { drawOnChartArea: false }, title: { display: true, text: 'tip [mm]' },
};
charts.vib.update('none');

let jobId = null;
let dirty = false;

function clearTraces() {
  for (const c of Object.values(charts)) for (const d of c.data.datasets) d.data = [];
  dirty = true;
}

function drawLimits(t0, t1) {
  const lim = window.flexctl.limits;
  if (!lim) return;
  for (const [c, v] of [[charts.vm, lim.v_m_v], [charts.vp, lim.v_p_v]]) {
    c.data.datasets[1].data = [{ x: t0, y: v }, { x: t1, y: v }];
    c.data.datasets[2].data = [{ x: t0, y: -v }, { x: t1, y: -v }];
  }
}

function push(ds, x, y) {
  ds.data.push({ x, y });
  while (ds.data.length > 0 && ds.data[0].x < x - WINDOW_S) ds.data.shift();
}

function setText(id, text) { document.getElementById(id).textContent = text; }

let lastState = null;

function onEvent(ev) {
  window.flexctl.events++;
  if (ev.state !== lastState) {
    if (lastState === 'running' || lastState === 'stopping') loadRuns();
    lastState = ev.state;
  }
  window.flexctl.state = ev.state || 'disconnected';
  const stateBadge = document.getElementById('state');
  stateBadge.textContent = window.flexctl.state;
  stateBadge.className = 'badge ' + (ev.state === 'running' ? 'ok' : ev.state === 'fault' ? 'bad' : '');
  setText('s-state', window.flexctl.state);
  setText('s-fault', ev.last_fault || 'none');
  if (ev.dropped !== undefined) setText('s-dropped', String(ev.dropped));
  const job = ev.job;
  if (!job || !job.progress) return;
  if (job.id !== jobId) { jobId = job.id; clearTraces(); }
  const p = job.progress;
  setText('s-scheme', job.scheme);
  setText('s-model', job.model || job.model_path || '-');
  setText('s-elapsed', p.elapsed_s.toFixed(2) + (job.duration_s > 0 ? ' / ' + job.duration_s + ' s' : ' s'));
  setText('s-supervisor', p.supervisor + (p.fault !== 'none' ? ' (' + p.fault + ')' : ''));
  setText('s-wake', p.wake_late_max_us.toFixed(0) + ' us');
  setText('s-compute', p.compute_max_us.toFixed(0) + ' us');
  setText('s-overruns', String(p.overruns));
  const t = p.elapsed_s;
  push(charts.theta.data.datasets[0], t, p.theta_deg);
  push(charts.theta.data.datasets[1], t, p.setpoint_deg);
  push(charts.vib.data.datasets[0], t, p.vibration_v);
  if (typeof p.tip_mm === 'number') {
    charts.vib.data.datasets[1].hidden = false;
    push(charts.vib.data.datasets[1], t, p.tip_mm);
  }
  push(charts.vm.data.datasets[0], t, p.u_applied_v[0]);
  push(charts.vp.data.datasets[0], t, p.u_applied_v[1]);
  const t0 = Math.max(0, t - WINDOW_S);
  drawLimits(t0, t0 + WINDOW_S);
  for (const c of Object.values(charts)) {
    c.options.scales.x.min = t0;
    c.options.scales.x.max = t0 + WINDOW_S;
  }
  window.flexctl.pending = { sample: p.sample, t_s: t, theta_deg: p.theta_deg,
                             setpoint_deg: p.setpoint_deg, vibration_v: p.vibration_v, tip_mm: p.tip_mm,
                             v_m: p.u_applied_v[0], v_p: p.u_applied_v[1], job: job.id };
  window.flexctl.trail.push(window.flexctl.pending);
  if (window.flexctl.trail.length > 200) window.flexctl.trail.shift();
  dirty = true;
}

function frame() {
  if (dirty) {
    for (const c of Object.values(charts)) c.update('none');
    window.flexctl.redraws++;
    window.flexctl.latest = window.flexctl.pending;
    dirty = false;
  }
  requestAnimationFrame(frame);
}
requestAnimationFrame(frame);

function connect() {
  const conn = document.getElementById('conn');
  const es = new EventSource('/api/events');
  es.addEventListener('hello', (m) => {
    const h = JSON.parse(m.data);
    window.flexctl.limits = h.limits || null;
    conn.textContent = h.ok ? 'live' : 'service down';
    conn.className = 'badge ' + (h.ok ? 'ok' : 'bad');
  });
  es.onmessage = (m) => {
    const ev = JSON.parse(m.data);
    if (ev.event === 'disconnected') {
      conn.textContent = 'service down'; conn.className = 'badge bad';
      return;
    }
    conn.textContent = 'live'; conn.className = 'badge ok';
    onEvent(ev);
  };
  es.onerror = () => { conn.textContent = 'reconnecting'; conn.className = 'badge bad'; };
}
connect();

function fmt(v, digits) { return typeof v === 'number' ? v.toFixed(digits) : '-'; }

// The past runs: their metrics and files, newest first; fetched at load, when a job ends and
// every few seconds, so that a transition the stream skipped (a reconnect, a dropped event)
// still shows the run.
const RUNS_REFRESH_MS = 5000;
async function loadRuns() {
  let r;
  try {
    r = await fetch('/api/runs');
  } catch (e) {  // the bridge restarting: ask again shortly
    setTimeout(loadRuns, 1000);
    return;
  }
  if (!r.ok) {  // e.g. 429 while something else floods the bridge: ask again shortly
    setTimeout(loadRuns, 1000);
    return;
  }
  const body = document.querySelector('#runs tbody');
  body.textContent = '';
  for (const run of (await r.json()).runs) {
    const m = run.metrics && run.metrics.runs ? run.metrics.runs[0] : {};
    const tr = document.createElement('tr');
    const cells = [run.name, run.run ? run.run.exit || 'running' : '-', fmt(m.theta_final_deg, 2),
                   fmt(m.rotation_time_s, 2), fmt(m.damping_ratio_pct, 1), fmt(m.motor_v_peak, 2),
                   fmt(m.pzt_v_peak, 1)];
    for (const c of cells) {
      const td = document.createElement('td');
      td.textContent = c;
      tr.appendChild(td);
    }
    const files = document.createElement('td');
    for (const f of run.files) {
      const a = document.createElement('a');
      a.href = '/runs/' + encodeURIComponent(run.name) + '/' + encodeURIComponent(f);
      a.textContent = f;
      if (f.endsWith('.csv')) a.download = run.name + '-' + f;
      files.appendChild(a);
    }
    tr.appendChild(files);
    body.appendChild(tr);
  }
  window.flexctl.runs = document.querySelectorAll('#runs tbody tr').length;
}
loadRuns();
setInterval(loadRuns, RUNS_REFRESH_MS);

async function control(path, body) {
  const headers = { 'Content-Type': 'application/json', 'X-Flexctl': '1' };
  if (token()) headers['Authorization'] = 'Bearer ' + token();
  const msg = document.getElementById('message');
  try {
    const r = await fetch(path, { method: 'POST', headers, body: JSON.stringify(body || {}) });
    const a = await r.json();
    window.flexctl.lastControl = { path, status: r.status, answer: a };
    msg.textContent = r.ok ? path.replace('/api/', '') + ': ok'
                           : r.status + ' ' + (a.error ? a.error.message : '');
  } catch (e) {
    msg.textContent = String(e);
  }
}

document.getElementById('run-form').addEventListener('submit', (e) => {
  e.preventDefault();
  const body = { scheme: document.getElementById('scheme').value };
  const sp = document.getElementById('setpoint').value;
  const d = document.getElementById('duration').value;
  const m = document.getElementById('model').value.trim();
  if (sp !== '') body.setpoint_deg = Number(sp);
  if (d !== '') body.duration_s = Number(d);
  if (m !== '' && m !== 'exact') body.model = m;
  control('/api/run', body);
});
document.getElementById('btn-setpoint').addEventListener('click', () =>
  control('/api/setpoint', { deg: Number(document.getElementById('new-setpoint').value) }));
document.getElementById('btn-identify').addEventListener('click', () => control('/api/identify'));
document.getElementById('btn-stop').addEventListener('click', () => control('/api/stop'));
document.getElementById('btn-token').addEventListener('click', () => {
  const t = prompt('Control token (the file web.token in flexctl\'s runtime directory):');
  if (t !== null) localStorage.setItem(TOKEN_KEY, t.trim());
  setTokenState();
});
