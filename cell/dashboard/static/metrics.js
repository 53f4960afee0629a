// The plan's metrics as a definition list (lengths mm, times s).
"use strict";

function planMetrics(plan) {
  const m = plan.metrics || {}, v = plan.validation || {};
  const ratio = m.random_free_travel_mm ? (100 * m.free_travel_mm / m.random_free_travel_mm).toFixed(0) + " % of random" : "";
  return [
    ["method", (plan.method || "-") + " (seed " + plan.seed + ")"],
    ["contours", String((plan.contours || []).length)],
    ["draw length", TC.num(m.draw_length_mm, 1, "mm")],
    ["free travel", TC.num(m.free_travel_mm, 1, "mm") + (ratio ? " (" + ratio + ")" : "")],
    ["random order's free travel", TC.num(m.random_free_travel_mm, 1, "mm")],
    ["cycle time", TC.num(m.cycle_time_s, 1, "s") + " (drawing " + TC.num(m.draw_time_s, 1, "s") + ", moves " + TC.num(m.transit_time_s, 1, "s") + ")"],
    ["max deviation", TC.num(v.max_deviation_mm !== undefined ? v.max_deviation_mm : m.max_deviation_mm, 3, "mm")],
    ["validation", v.passed === undefined ? "-" : v.passed ? "passed" : "FAILED (" + (v.failures || []).length + " failures)"],
    ["planning time", TC.num(m.planning_time_s, 2, "s")],
    ["drawing speed", TC.num(plan.draw_speed_mm_s, 0, "mm/s")],
  ];
}

function fillKv(dl, rows) {
  dl.replaceChildren(...rows.flatMap(([k, v]) => [TC.el("dt", {}, k), TC.el("dd", {}, v)]));
}
