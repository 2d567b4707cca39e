// The dashboard's 3D view (docs/host-link.md H9): the robot from its telemetry (body
// pose, legs from the measured joint angles, feet in contact green), the height map the
// host has made so far (one column per mapped cell, coloured by height, a scale in mm)
// and the path. three.js, vendored (static/vendor/three); the page's import map gives
// every module the session's token. Frames as on the page: the world's X, Y, Z up, mm;
// the robot frame O_R of docs/geometry.md (+Y forward, +X toward legs 4-6).
//
// It draws on the page's own poll: index.html's draw(s) sends each /state snapshot in a
// "mrowa:state" event, with the /geometry answer. It renders only when something
// changed (a snapshot, the camera), not in a loop: the simulation shares the machine.

import * as THREE from "three";
import { OrbitControls } from "three/addons/controls/OrbitControls.js";

const FOOT_R_MM = 9;                  // the foot sphere (host/mapper.py: ground = centre - 9 mm)
const LEG_R_MM = 6;
const BODY_T_MM = 24;                 // the plate's thickness, centred on O_R's z = 0
const BODY_MARGIN_MM = 25;            // the plate reaches this far past the leg mounts
const COLUMN_BASE_MM = 12;            // mapped cells stand this far above the floor grid
const ROBOT_COLOUR = 0xd0209a;        // magenta: no height colour is near it (hue 40-240)
const CAMERA_START = new THREE.Vector3(0, -700, 520);    // behind and above, in O_R (mm)

const canvas = document.getElementById("view3d");
const box = document.getElementById("view3dbox");
const follow = document.getElementById("follow3d");

function fail(why) {                  // no WebGL here: say so; the 2D views go on
  box.dataset.error = why;
  document.getElementById("view3dnote").textContent = `3D view unavailable: ${why}`;
}

let renderer;
try {
  renderer = new THREE.WebGLRenderer({canvas, antialias: true});
} catch (e) {
  fail(String(e.message || e));
}
if (renderer) start(renderer);

function heightColour(h, lo, hi) {    // the 2D views' colour(): hsl(240 - 200 u, 70 %, 55 %)
  const u = hi > lo ? Math.min(1, Math.max(0, (h - lo) / (hi - lo))) : 0.5;
  return new THREE.Color().setHSL((240 - 200 * u) / 360, 0.7, 0.55, THREE.SRGBColorSpace);   // as CSS has it
}

function heightRange(cells) {         // as the 2D views: at least 2 mm wide
  if (!cells.length) return [-1, 1];
  let lo = Infinity, hi = -Infinity;
  for (const c of cells) { lo = Math.min(lo, c[2]); hi = Math.max(hi, c[2]); }
  if (hi - lo < 2) { const m = (hi + lo) / 2; lo = m - 1; hi = m + 1; }
  return [lo, hi];
}

function fk(g, q) {                   // Eq. (2) in O_i, then O_R (Eq. (1)); q in degrees
  const r = q.map(v => v * Math.PI / 180);
  const reach = (d2, d3) => Math.cos(r[1] + r[2]) * d3 + Math.cos(r[1]) * d2 + g.d1;
  const local = [[0, 0, 0], [g.d1 * Math.cos(r[0]), g.d1 * Math.sin(r[0]), 0],
    [Math.cos(r[0]) * reach(g.d2, 0), Math.sin(r[0]) * reach(g.d2, 0), Math.sin(r[1]) * g.d2],
    [Math.cos(r[0]) * reach(g.d2, g.d3), Math.sin(r[0]) * reach(g.d2, g.d3),
     Math.sin(r[1] + r[2]) * g.d3 + Math.sin(r[1]) * g.d2]];
  const s = g.rot_z_pi ? -1 : 1;
  return local.map(p => new THREE.Vector3(g.l1 + s * p[0], g.l2 + s * p[1], p[2]));
}

function start(renderer) {
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.setSize(canvas.width, canvas.height, false);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xeef1f4);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a8a, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(-400, -600, 1200);
  scene.add(sun);

  const camera = new THREE.PerspectiveCamera(45, canvas.width / canvas.height, 5, 30000);
  camera.up.set(0, 0, 1);             // Z up, as the world
  camera.position.copy(CAMERA_START);
  const controls = new OrbitControls(camera, canvas);     // drag: orbit, right/shift-drag: pan, wheel: zoom
  controls.screenSpacePanning = true;
  controls.maxDistance = 8000;
  controls.minDistance = 150;

  // the floor: a 100 mm grid below the lowest mapped cell (and the start's floor), kept
  // under the robot
  const grid = new THREE.GridHelper(4000, 40, 0x98a0a8, 0xc0c6cc);
  grid.rotation.x = Math.PI / 2;      // GridHelper lies in XZ; the world's floor is XY
  scene.add(grid);

  // the height map: one column per mapped cell, from the floor grid to the cell's height
  let columns = null;
  const column = new THREE.BoxGeometry(1, 1, 1);
  const columnMat = new THREE.MeshLambertMaterial();
  function setColumns(s, lo, hi, floor) {
    const n = s.cells.length;
    if (!columns || columns.instanceMatrix.count < n) {      // room for n, doubling
      if (columns) { scene.remove(columns); columns.dispose(); }
      columns = new THREE.InstancedMesh(column, columnMat, Math.max(256, 2 * n));
      scene.add(columns);
    }
    const m = new THREE.Matrix4(), c = s.cell_mm;
    s.cells.forEach(([i, j, h], k) => {
      const z0 = floor, z1 = Math.max(h, floor + 1);
      m.makeScale(c, c, z1 - z0).setPosition((i + 0.5) * c, (j + 0.5) * c, (z0 + z1) / 2);
      columns.setMatrixAt(k, m);
      columns.setColorAt(k, heightColour(h, lo, hi));
    });
    columns.count = n;
    columns.instanceMatrix.needsUpdate = true;
    if (columns.instanceColor) columns.instanceColor.needsUpdate = true;
  }

  // the path: a ribbon 8 mm wide just above the ground the map has near each point
  const pathMat = new THREE.MeshBasicMaterial({color: 0x333333, side: THREE.DoubleSide});
  const path = new THREE.Mesh(new THREE.BufferGeometry(), pathMat);
  scene.add(path);
  function setPath(s, floor) {
    const blocks = new Map();         // 100 mm blocks: the mean height of their mapped cells
    for (const [i, j, h] of s.cells) {
      const key = `${Math.floor(i * s.cell_mm / 100)},${Math.floor(j * s.cell_mm / 100)}`;
      const b = blocks.get(key) || [0, 0]; b[0] += h; b[1] += 1; blocks.set(key, b);
    }
    const ground = (x, y) => {        // the blocks around: the body's path has feet beside it
      const bx = Math.floor(x / 100), by = Math.floor(y / 100);
      let sum = 0, n = 0;
      for (let dx = -1; dx <= 1; dx++) for (let dy = -1; dy <= 1; dy++) {
        const b = blocks.get(`${bx + dx},${by + dy}`); if (b) { sum += b[0]; n += b[1]; } }
      return n ? sum / n : floor;
    };
    const pts = s.trail, pos = [], idx = [];
    for (let k = 0; k < pts.length; k++) {
      const a = pts[Math.max(0, k - 1)], b = pts[Math.min(pts.length - 1, k + 1)];
      let dx = b[0] - a[0], dy = b[1] - a[1]; const l = Math.hypot(dx, dy) || 1; dx /= l; dy /= l;
      const z = ground(pts[k][0], pts[k][1]) + 2;
      pos.push(pts[k][0] - 4 * dy, pts[k][1] + 4 * dx, z, pts[k][0] + 4 * dy, pts[k][1] - 4 * dx, z);
      if (k) idx.push(2 * k - 2, 2 * k - 1, 2 * k, 2 * k - 1, 2 * k + 1, 2 * k);
    }
    const geo = new THREE.BufferGeometry();
    geo.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
    geo.setIndex(idx);
    path.geometry.dispose();
    path.geometry = geo;
  }

  // the robot: a group in O_R, placed at the telemetry's pose
  const robot = new THREE.Group();
  robot.rotation.order = "ZXY";       // R = Rz(yaw)·Rx(pitch)·Ry(roll), docs/geometry.md
  scene.add(robot);
  const bodyMat = new THREE.MeshLambertMaterial({color: ROBOT_COLOUR});
  const legMat = new THREE.MeshLambertMaterial({color: 0x3a3a3a});
  const footUp = new THREE.MeshLambertMaterial({color: 0xffffff});
  const footDown = new THREE.MeshLambertMaterial({color: 0x00aa00});
  const segment = new THREE.CylinderGeometry(LEG_R_MM, LEG_R_MM, 1, 10);
  const ball = new THREE.SphereGeometry(FOOT_R_MM, 16, 12);
  let legs = null;                    // per leg: three segments and a foot
  function buildRobot(geo) {
    const xs = geo.legs.map(g => g.l1), ys = geo.legs.map(g => g.l2);
    const w = Math.max(...xs) - Math.min(...xs) + 2 * BODY_MARGIN_MM;
    const l = Math.max(...ys) - Math.min(...ys) + 2 * BODY_MARGIN_MM;
    robot.add(new THREE.Mesh(new THREE.BoxGeometry(w, l, BODY_T_MM), bodyMat));
    const nose = new THREE.Mesh(new THREE.ConeGeometry(22, 50, 4), legMat);   // heading: +Y
    nose.position.set(0, l / 2 - 30, BODY_T_MM / 2 + 4);
    nose.scale.set(1, 1, 0.25);
    robot.add(nose);
    legs = geo.legs.map(() => {
      const segs = [0, 1, 2].map(() => { const m = new THREE.Mesh(segment, legMat); robot.add(m); return m; });
      const foot = new THREE.Mesh(ball, footUp); robot.add(foot);
      return {segs, foot};
    });
  }
  const yAxis = new THREE.Vector3(0, 1, 0);
  function setLeg(leg, pts, contact) {
    leg.segs.forEach((m, k) => {
      const a = pts[k], b = pts[k + 1], d = b.clone().sub(a), l = d.length();
      m.visible = l > 0.5;
      m.position.copy(a).add(b).multiplyScalar(0.5);
      m.quaternion.setFromUnitVectors(yAxis, d.divideScalar(l || 1));
      m.scale.set(1, l || 1, 1);
    });
    leg.foot.position.copy(pts[3]);
    leg.foot.material = contact ? footDown : footUp;
  }

  // the colour scale beside the canvas, in mm, as the map view's
  const scale = document.getElementById("scale3d");
  function setScale(lo, hi) {
    const stops = [];
    for (let k = 0; k <= 10; k++) stops.push(`#${heightColour(lo + (hi - lo) * k / 10, lo, hi).getHexString(THREE.SRGBColorSpace)}`);
    document.getElementById("scale3dbar").style.background = `linear-gradient(to right, ${stops.join(", ")})`;
    document.getElementById("scale3dlo").textContent = `${lo.toFixed(1)} mm`;
    document.getElementById("scale3dhi").textContent = `${hi.toFixed(1)} mm`;
    scale.dataset.lo = lo.toFixed(1); scale.dataset.hi = hi.toFixed(1);
  }

  // the camera: orbit, pan and zoom are the user's; "follow" keeps the target on the
  // robot (the user's angle and distance kept); a pan turns follow off
  let placed = false, panFrom = null;
  const robotAt = new THREE.Vector3();
  controls.addEventListener("start", () => { panFrom = controls.target.clone(); });
  controls.addEventListener("end", () => {
    if (panFrom && controls.target.distanceTo(panFrom) > 1) { follow.checked = false; box.dataset.follow = "0"; }
    panFrom = null;
  });
  function aim() {
    if (!follow.checked) return;
    const off = camera.position.clone().sub(controls.target);
    controls.target.copy(robotAt);
    camera.position.copy(robotAt).add(off);
    controls.update();
  }
  follow.addEventListener("change", () => { box.dataset.follow = follow.checked ? "1" : "0"; aim(); redraw(); });
  box.dataset.follow = follow.checked ? "1" : "0";

  let frames = 0, pending = false;
  function redraw() {
    if (pending) return;
    pending = true;
    requestAnimationFrame(() => {
      pending = false;
      renderer.render(scene, camera);
      const p = robotAt.clone().project(camera);  // where the robot is on the canvas, 0..1
      box.dataset.robotU = ((p.x + 1) / 2).toFixed(3);
      box.dataset.robotV = ((1 - p.y) / 2).toFixed(3);
      box.dataset.frames = ++frames;
    });
  }
  controls.addEventListener("change", redraw);

  document.addEventListener("mrowa:state", ev => {
    const {state: s, geometry: geo} = ev.detail;
    const t = s.telemetry;
    if (!t || !geo) return;
    if (!legs) buildRobot(geo);
    const [lo, hi] = heightRange(s.cells);
    const floor = Math.min(0, lo) - COLUMN_BASE_MM;
    grid.position.set(Math.round(t.x_mm / 100) * 100, Math.round(t.y_mm / 100) * 100, floor);
    setColumns(s, lo, hi, floor);
    setPath(s, floor);
    setScale(lo, hi);
    const d = Math.PI / 180;
    robot.position.set(t.x_mm, t.y_mm, t.z_mm);
    robot.rotation.set(t.pitch_deg * d, t.roll_deg * d, t.yaw_deg * d);
    t.legs.forEach((g, i) => setLeg(legs[i], fk(geo.legs[i], g.q_deg), (g.flags & 4) !== 0));
    robotAt.set(t.x_mm, t.y_mm, t.z_mm);
    if (!placed) {                    // first sight: behind the robot, looking at it
      placed = true;
      camera.position.copy(CAMERA_START).applyAxisAngle(new THREE.Vector3(0, 0, 1), t.yaw_deg * d).add(robotAt);
      controls.target.copy(robotAt);
      controls.update();
    }
    aim();
    box.dataset.cells = s.cells.length;
    box.dataset.state = t.state;      // 0 standing, 1 walking, 2 halted, 3 done (H4)
    box.dataset.contacts = t.legs.filter(g => g.flags & 4).length;
    box.dataset.robot = `${t.x_mm.toFixed(1)} ${t.y_mm.toFixed(1)} ${t.z_mm.toFixed(1)}`;
    redraw();
  });
  box.dataset.ready = "1";
}
