// Forward kinematics of a plan's robot, in the browser: joint angles (rad) -> the TCP's position
// in the work-plane frame (mm). The plan report (jobs/<id>/plan, docs/zenoh-api.md) gives the
// standard D-H table robot.dh (rows [a_mm, d_mm, alpha_deg, theta_offset_deg]; link transform
// A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i + theta_offset_i), the flange->TCP
// transform tool_offset_mm (4x4) and the work_plane (origin_mm in the base frame; rotation whose
// columns are the plane's x, y and normal in the base frame). A URDF robot has no D-H table:
// null then (no tool marker).
"use strict";

function matmul4(a, b) {
  const out = [];
  for (let i = 0; i < 4; i++) {
    out.push([]);
    for (let j = 0; j < 4; j++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[i][k] * b[k][j];
      out[i].push(s);
    }
  }
  return out;
}

function dhLink(a, d, alpha, theta) {
  const ct = Math.cos(theta), st = Math.sin(theta), ca = Math.cos(alpha), sa = Math.sin(alpha);
  return [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]];
}

// A function q (6 rad) -> [x, y, height] of the TCP on the plan's work plane (mm), or null.
function planeLocator(plan) {
  const robot = plan.robot || {};
  if (!robot.dh || !plan.tool_offset_mm || !plan.work_plane) return null;
  const rad = Math.PI / 180, dh = robot.dh, tool = plan.tool_offset_mm;
  const origin = plan.work_plane.origin_mm, r = plan.work_plane.rotation;
  return function (q) {
    let t = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]];
    dh.forEach(([a, d, alpha, offset], i) => { t = matmul4(t, dhLink(a, d, alpha * rad, q[i] + offset * rad)); });
    t = matmul4(t, tool);
    const p = [t[0][3] - origin[0], t[1][3] - origin[1], t[2][3] - origin[2]];
    // plane coordinates = p . (plane x, plane y, normal) = p @ rotation
    return [0, 1, 2].map((c) => p[0] * r[0][c] + p[1] * r[1][c] + p[2] * r[2][c]);
  };
}
