// A job's page: its record (events), plan report, plots (the plan drawn to scale, joint limit usage).
"use strict";

const [, , jobCell, , jobName] = location.pathname.split("/").map(decodeURIComponent);
const base = "/api/cell/" + encodeURIComponent(jobCell) + "/jobs/" + encodeURIComponent(jobName);
document.getElementById("job-id").textContent = jobName;
const cellLink = document.getElementById("cell-link");
cellLink.href = "/cell/" + encodeURIComponent(jobCell);
cellLink.textContent = "cell " + jobCell;

function limitBars(usage) {
  const ns = "http://www.w3.org/2000/svg", kinds = Object.keys(usage), joints = 6, w = 360, rowH = 16;
  const svg = document.createElementNS(ns, "svg");
  svg.setAttribute("viewBox", "0 0 " + w + " " + (kinds.length * (joints * rowH + 24)));
  svg.setAttribute("width", "100%");
  let y = 0;
  for (const kind of kinds) {
    const title = document.createElementNS(ns, "text");
    title.setAttribute("x", "0"); title.setAttribute("y", String(y + 14)); title.textContent = kind;
    svg.append(title); y += 20;
    usage[kind].forEach((u, j) => {
      const label = document.createElementNS(ns, "text");
      label.setAttribute("x", "0"); label.setAttribute("y", String(y + 11)); label.setAttribute("font-size", "11");
      label.textContent = "J" + (j + 1) + " " + (100 * u).toFixed(0) + " %";
      const bar = document.createElementNS(ns, "rect");
      bar.setAttribute("x", "80"); bar.setAttribute("y", String(y + 2)); bar.setAttribute("height", "10");
      bar.setAttribute("width", String(Math.max(0, Math.min(1, u)) * (w - 90)));
      bar.setAttribute("fill", u > 0.999 ? "#e0a03a" : "#2f80ed");
      svg.append(label, bar); y += rowH;
    });
    y += 4;
  }
  return svg;
}

async function load() {
  const [info, planReply] = await Promise.all([fetch(base + "/info").then((r) => r.json()), fetch(base + "/plan").then((r) => r.json())]);
  if (info.error) { fillKv(document.getElementById("record"), [["error", info.error + ": " + (info.details || "")]]); return; }
  const error = info.error_code || (info.error ? info.error.error : null);
  fillKv(document.getElementById("record"), [
    ["state", info.state], ["submitted", TC.time(info.submitted_at)], ["updated", TC.time(info.updated_at)],
    ["priority", String(info.priority)], ["dry run", info.dry_run ? "yes" : "no"],
    ["error", info.error ? info.error.error + ": " + (info.error.message || "") : error || "none"],
  ]);
  document.getElementById("events").replaceChildren(...(info.events || []).map((e) =>
    TC.el("tr", {}, TC.el("td", {}, TC.badge(e.state)), TC.el("td", {}, TC.time(e.at)), TC.el("td", {}, e.error ? e.error.error || String(e.error) : ""))));
  const ex = info.execution;
  if (ex) fillKv(document.getElementById("execution"), [
    ["reason", ex.reason], ["setpoints sent", String(ex.sent)], ["started", TC.time(ex.started_at)], ["finished", TC.time(ex.finished_at)],
    ["late cycles", String(ex.late_cycles)], ["send interval p50 / p99", TC.num(1000 * ex.interval_p50_s, 2, "ms") + " / " + TC.num(1000 * ex.interval_p99_s, 2, "ms")],
  ]);
  const plan = planReply.plan;
  if (!plan) { fillKv(document.getElementById("metrics"), [["plan", "none (not planned)"]]); return; }
  fillKv(document.getElementById("metrics"), planMetrics(plan));
  if (plan.contours) {
    const view = new PlaneView(document.getElementById("plane"));
    view.drawnUpTo = info.state === "done" ? Infinity : -1;
    view.setPlan(plan);
  }
  const usage = (plan.validation && plan.validation.limit_usage) || (plan.metrics && plan.metrics.limit_usage);
  if (usage) document.getElementById("limits").replaceChildren(limitBars(usage));
  document.body.dataset.loaded = "1";
}

load();
