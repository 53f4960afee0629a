// The cell page: live state, queue, the running job on the work plane; operator actions.
"use strict";

const FINAL = new Set(["done", "failed", "cancelled", "interrupted"]);
const cellId = decodeURIComponent(location.pathname.split("/")[2]);
const plane = new PlaneView(document.getElementById("plane"));
const rows = new Map();
let planJob = null, planAsked = null, operator = false, locate = null;
let trailJob = null, trailJoints = []; // the running job's joint samples (rad), from the server
let speedJob = null, speedPercent = 100, speedBusy = false; // the running job and its asked speed, %
// The operator's speed buttons: what each asks for, from the speed asked now (%), as tracecell watch's keys.
const SPEED_STEPS = [["down", "\u221210 %", (p) => Math.max(10, p - 10)], ["up", "+10 %", (p) => Math.min(100, p + 10)],
  ["full", "100 %", () => 100]];

document.getElementById("cell-id").textContent = cellId;

function setText(id, text) { const node = document.getElementById(id); if (node.textContent !== text) node.textContent = text; }

async function loadPlan(jobId) {
  planAsked = jobId;
  const reply = await (await fetch("/api/cell/" + encodeURIComponent(cellId) + "/jobs/" + encodeURIComponent(jobId) + "/plan")).json();
  if (!reply.plan) { planAsked = null; return; }
  planJob = jobId;
  locate = planeLocator(reply.plan);
  plane.trail = locate && trailJob === jobId ? trailJoints.map(locate) : [];
  if (!locate) setText("tool", "unknown (the plan's robot has no D-H table)");
  plane.setPlan(reply.plan);
  fillKv(document.getElementById("metrics"), planMetrics(reply.plan));
}

async function cancelJob(jobId, button) {
  button.disabled = true;
  const { status, doc } = await TC.post("/api/cell/" + encodeURIComponent(cellId) + "/jobs/" + encodeURIComponent(jobId) + "/cancel");
  button.title = status === 200 ? "cancel " + (doc.cancel || doc.state) : doc.details || doc.error;
  if (status !== 200) button.disabled = false;
}

function speedButtons() {
  const control = document.getElementById("speed-control");
  for (const [name, label, next] of SPEED_STEPS) {
    const b = TC.el("button", { type: "button", "data-speed": name, disabled: true }, label);
    b.addEventListener("click", () => setSpeed(next(speedPercent)));
    control.append(b);
  }
}

function enableSpeed() {
  for (const b of document.querySelectorAll("#speed-control button")) b.disabled = speedBusy || !speedJob;
}

async function setSpeed(percent) {
  if (!speedJob) return;
  speedBusy = true; enableSpeed();
  const url = "/api/cell/" + encodeURIComponent(cellId) + "/jobs/" + encodeURIComponent(speedJob) + "/speed";
  try {
    const { status, doc } = await TC.post(url, { percent: percent });
    const out = document.getElementById("speed-result");
    out.dataset.status = String(status);
    out.className = status === 200 ? "muted" : "error";
    out.textContent = status === 200 ? "asked " + doc.percent + " %" : (doc.error || "error") + ": " + (doc.details || "");
  } finally {
    speedBusy = false; enableSpeed();
  }
}

function jobRow(job) {
  let row = rows.get(job.id);
  if (!row) {
    const link = TC.el("a", { href: "/cell/" + encodeURIComponent(cellId) + "/job/" + encodeURIComponent(job.id) }, job.id);
    row = TC.el("tr", { "data-job": job.id }, TC.el("td", {}, link), TC.el("td", {}), TC.el("td", {}), TC.el("td", {}), TC.el("td", {}), TC.el("td", {}));
    rows.set(job.id, row);
  }
  const cells = row.children;
  const state = job.state;
  if (row.dataset.state !== state) {
    row.dataset.state = state;
    cells[1].replaceChildren(TC.badge(state));
  }
  cells[2].textContent = TC.time(job.submitted_at);
  cells[3].textContent = TC.age(job.submitted_at ? Date.now() / 1000 - job.submitted_at : null);
  cells[4].textContent = job.error ? job.error.error + ": " + (job.error.message || "") : TC.progressText(job.progress);
  const wantCancel = operator && !FINAL.has(state);
  const button = cells[5].querySelector("button");
  if (wantCancel && !button) {
    const b = TC.el("button", { class: "cancel", "data-job": job.id, type: "button" }, "Cancel");
    b.addEventListener("click", () => cancelJob(job.id, b));
    cells[5].append(b);
  } else if (!wantCancel && button) button.remove();
  return row;
}

function render(doc) {
  if (doc.unknown) { setText("state", "not seen yet"); return; }
  const word = TC.cellState(doc);
  const state = document.getElementById("state");
  if (state.dataset.state !== word) { state.dataset.state = word; state.replaceChildren(TC.badge(word)); }
  setText("daemon", (doc.daemon || "-") + ", queue " + (doc.queue_depth ?? "-"));
  setText("robot", (doc.robot || "-") + (doc.robot_error ? " (" + doc.robot_error + ")" : ""));
  setText("heartbeat", TC.age(doc.heartbeat_age_s) + (doc.lost_at ? ", lost at " + TC.clock(doc.lost_at) : ""));
  const inst = doc.instance;
  setText("holder", inst ? "pid " + inst.pid + " on " + inst.host + ", started " + TC.time(inst.started_at) : "-");
  const err = doc.last_error;
  setText("last-error", err ? err.job + ": " + err.error + " at " + TC.clock(err.at) + " (" + (err.message || "") + ")" : "none");

  const body = document.getElementById("jobs");
  const wanted = doc.jobs.map(jobRow);
  if (wanted.length !== body.children.length || wanted.some((r, i) => body.children[i] !== r)) body.replaceChildren(...wanted);

  const jobId = doc.current_job || doc.trail_job;
  setText("job-id", jobId || "(none)");
  if (jobId && jobId !== planJob && jobId !== planAsked) loadPlan(jobId);
  const job = doc.jobs.find((j) => j.id === jobId);
  const p = job && job.progress;
  const fraction = job && job.state === "done" ? 1 : p ? p.fraction : 0;
  document.getElementById("progress-bar").style.width = (100 * fraction).toFixed(1) + "%";
  const progress = document.getElementById("progress");
  progress.dataset.fraction = String(fraction);
  progress.dataset.job = jobId || "";
  progress.dataset.eta = p && p.eta_s !== undefined ? String(p.eta_s) : "";
  setText("progress", job ? job.state + (p ? ": " + TC.progressText(p) : "") : "");
  const speed = document.getElementById("speed");
  const percent = p && p.speed !== undefined ? 100 * p.speed : null;
  speed.dataset.percent = percent === null ? "" : String(percent);
  speed.dataset.job = jobId || "";
  setText("speed", percent === null ? "-" : percent.toFixed(0) + " %");
  speedJob = job && job.state === "running" && percent !== null ? jobId : null;
  speedPercent = percent === null ? 100 : percent;
  enableSpeed();
  if (doc.trail_reset) { trailJob = doc.trail_job; trailJoints = []; if (planJob === trailJob) plane.trail = []; }
  trailJoints.push(...doc.trail);
  if (planJob && planJob === jobId) {
    if (locate && planJob === trailJob) plane.trail.push(...doc.trail.map(locate));
    plane.drawnUpTo = job && job.state === "done" ? Infinity : p && p.contour !== null && p.contour !== undefined ? plane.position.get(p.contour) : plane.drawnUpTo;
    const joints = doc.joints || {};
    if (locate && joints.job === jobId && joints.joints_rad) {
      const [x, y, h] = locate(joints.joints_rad);
      plane.tool = { x_mm: x, y_mm: y, height_mm: h };
      const tool = document.getElementById("tool");
      tool.dataset.x = x.toFixed(3); tool.dataset.y = y.toFixed(3); tool.dataset.job = jobId;
      tool.textContent = "x " + x.toFixed(1) + " mm, y " + y.toFixed(1) + " mm, height " + h.toFixed(1) + " mm";
    }
    plane.draw();
  }
}

document.getElementById("submit-form").addEventListener("submit", async (event) => {
  event.preventDefault();
  const form = event.target;
  const { status, doc } = await TC.post("/api/cell/" + encodeURIComponent(cellId) + "/submit", new FormData(form));
  const out = document.getElementById("submit-result");
  out.className = status === 200 ? "" : "error";
  out.dataset.status = String(status);
  out.textContent = status === 200 ? "queued as " + doc.id : (doc.error || "error") + ": " + JSON.stringify(doc.details || "");
});

TC.session.then((session) => {
  operator = session.role === "operator";
  document.getElementById("operator").hidden = !operator;
  if (operator) speedButtons();
  document.getElementById("role").textContent = "as " + session.role;
  TC.stream("/api/events/cell/" + encodeURIComponent(cellId), render);
});
