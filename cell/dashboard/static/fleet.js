// The fleet page: one row per cell seen under the prefix, live.
"use strict";

const fleetRows = new Map();

function cellRow(c) {
  let row = fleetRows.get(c.cell);
  if (!row) {
    const link = TC.el("a", { href: "/cell/" + encodeURIComponent(c.cell) }, c.cell);
    row = TC.el("tr", { "data-cell": c.cell }, TC.el("td", {}, link), ...Array.from({ length: 7 }, () => TC.el("td", {})));
    fleetRows.set(c.cell, row);
  }
  const word = TC.cellState(c);
  const td = row.children;
  if (row.dataset.state !== word) { row.dataset.state = word; td[1].replaceChildren(TC.badge(word)); }
  td[2].textContent = (c.robot || "-") + (c.robot_error ? " (" + c.robot_error + ")" : "");
  td[3].textContent = TC.age(c.heartbeat_age_s) + (c.lost_at ? ", lost at " + TC.clock(c.lost_at) : "");
  td[4].textContent = c.queue_depth ?? "-";
  td[5].textContent = c.current_job || "-";
  row.dataset.job = c.current_job || "";
  row.dataset.fraction = c.progress ? String(c.progress.fraction) : "";
  td[6].textContent = TC.progressText(c.progress);
  td[7].textContent = c.last_error ? c.last_error.error + " (" + c.last_error.job + ")" : "";
  return row;
}

TC.session.then((session) => {
  document.getElementById("role").textContent = "as " + session.role;
  TC.stream("/api/events/fleet", (doc) => {
    document.getElementById("cells").replaceChildren(...doc.cells.map(cellRow));
    document.getElementById("updated").textContent = "updated " + TC.clock(doc.at);
  });
});
