// Shared helpers of the dashboard pages: the session (role, CSRF token), formatting (times in the
// viewer's local time zone), element building and Server-Sent Event streams that reconnect.
"use strict";

const TC = {};

TC.session = fetch("/api/session").then((r) => r.json());

TC.el = function (tag, attrs, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (v === null || v === undefined || v === false) continue;
    if (k === "class") node.className = v; else node.setAttribute(k, v === true ? "" : String(v));
  }
  for (const c of children.flat()) if (c !== null && c !== undefined) node.append(c instanceof Node ? c : String(c));
  return node;
};

// UNIX time (s) -> local date and time of the viewer.
TC.time = (t) => (t ? new Date(t * 1000).toLocaleString() : "-");
TC.clock = (t) => (t ? new Date(t * 1000).toLocaleTimeString() : "-");
TC.age = function (seconds) {
  if (seconds === null || seconds === undefined) return "-";
  if (seconds < 60) return seconds.toFixed(1) + " s";
  if (seconds < 3600) return (seconds / 60).toFixed(1) + " min";
  return (seconds / 3600).toFixed(1) + " h";
};
TC.num = (v, digits, unit) => (v === null || v === undefined || Number.isNaN(v) ? "-" : Number(v).toFixed(digits) + (unit ? " " + unit : ""));

// The state word of a cell summary: lost (no alive token), stale (no heartbeat for 3 periods), else the daemon's.
TC.cellState = function (c) {
  if (!c.alive) return c.lost_at ? "lost" : "unknown";
  const period = c.period_s || 1;
  if (c.heartbeat_age_s !== null && c.heartbeat_age_s > 3 * period) return "stale";
  return c.daemon || "unknown";
};

TC.badge = (word, extra) => TC.el("span", { class: "state state-" + word, "data-state": word, ...(extra || {}) }, word);

TC.stream = function (url, onDoc) {
  const source = new EventSource(url);
  source.onmessage = (event) => onDoc(JSON.parse(event.data));
  return source;
};

// A mutating call: ``body`` a FormData, or any other value sent as JSON.
TC.post = async function (url, body) {
  const session = await TC.session;
  const headers = { "X-Tracecell-CSRF": session.csrf };
  if (body !== undefined && !(body instanceof FormData)) { headers["Content-Type"] = "application/json"; body = JSON.stringify(body); }
  const response = await fetch(url, { method: "POST", body: body, headers: headers });
  return { status: response.status, doc: await response.json() };
};

TC.progressText = function (p) {
  if (!p) return "";
  const where = p.contour !== null && p.contour !== undefined ? "contour " + p.contour : p.segment;
  const slowed = p.speed !== undefined && p.speed < 1 ? ", speed " + (100 * p.speed).toFixed(0) + " %" : "";
  return (100 * p.fraction).toFixed(0) + " %, " + where + ", ETA " + TC.num(p.eta_s, 0, "s") + slowed;
};
