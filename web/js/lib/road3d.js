// The chase-view renderer: the road, its markings, the barricades and one car, in three.js.
//
// Inputs are geometry and poses only (the drive page and the Turing-test clips use it the
// same way, so a viewer never learns who drove):
//   const view = createRoad3D(canvas, geometry, { camera: "chase" });
//   view.setPose({ x, y, heading_rad, speed_kmh });
//   view.setTimeline(samples);  view.showAt(t_s);
//   view.render(); view.resize(); view.setMaxPixels(n); view.dispose();
// Options: camera ("chase" | "top"), maxPixels (drawn pixels at most), maxPixelRatio,
// flatUnlit (draw the flat ground, road and lines unlit, in the colour the lights give them:
// the same picture at a fraction of the per-pixel cost in software WebGL), antialias.
// `geometry` is the JSON of GET /api/tracks/{name}/geometry (metres, world x/y, heading
// counter-clockwise from +x), or the same shape cut to a stretch (then the lines are open).
// The world is z-up: the simulator's plane is z = 0.

import * as THREE from "three";

// The simulator's car (workers/sim/car.py) and barricade (workers/sim/layouts.py).
const CAR_LENGTH_M = 4.5;
const CAR_WIDTH_M = 1.8;
const CAR_HEIGHT_M = 1.4;
const BARRICADE_HEIGHT_M = 1.0;
const EDGE_LINE_HALF_M = 0.1; // painted edge lines, 0.2 m wide
const DIVIDER_HALF_M = 0.075;
const DASH_M = 6.0; // the lane divider: 6 m painted, 6 m gap
const GROUND_MARGIN_M = 400.0;
// Chase camera: behind and above the car, looking at a point ahead of it.
const CHASE_BACK_M = 11.0;
const CHASE_UP_M = 4.2;
const CHASE_AHEAD_M = 12.0;
const TOP_UP_M = 70.0;
const CHUNK_SEGMENTS = 50; // road pieces of 100 m at the 2 m export step

const COLORS = {
  sky: 0xbfd8ee,
  ground: 0x6f8f5a,
  road: 0x4a4d52,
  line: 0xf2f2f2,
  barricade: 0xd8452b,
  car: 0x2a6fdb,
  cabin: 0x1b2b44,
};

function isClosed(points, stepM) {
  if (points.length < 3) return false;
  const a = points[0];
  const b = points[points.length - 1];
  return Math.hypot(a[0] - b[0], a[1] - b[1]) < 2.5 * (stepM || 2.0);
}

// Unit normals (pointing left of the direction of travel) of a polyline.
function normals(points, closed) {
  const n = points.length;
  const out = new Array(n);
  for (let i = 0; i < n; i++) {
    const prev = points[closed ? (i - 1 + n) % n : Math.max(i - 1, 0)];
    const next = points[closed ? (i + 1) % n : Math.min(i + 1, n - 1)];
    const dx = next[0] - prev[0];
    const dy = next[1] - prev[1];
    const len = Math.hypot(dx, dy) || 1;
    out[i] = [-dy / len, dx / len];
  }
  return out;
}

// A flat band of half-width `half` along `points` at height z; `keep(i)` says whether the
// segment from point i to i+1 is drawn (dashes).
function ribbon(points, half, closed, z, keep = () => true, from = 0, to = Infinity) {
  const nrm = normals(points, closed);
  const n = points.length;
  const segs = Math.min(closed ? n : n - 1, to);
  const pos = [];
  const idx = [];
  for (let i = from; i < segs; i++) {
    if (!keep(i)) continue;
    const j = (i + 1) % n;
    const base = pos.length / 3;
    for (const k of [i, j]) {
      const [x, y] = points[k];
      const [nx, ny] = nrm[k];
      pos.push(x + nx * half, y + ny * half, z, x - nx * half, y - ny * half, z);
    }
    idx.push(base, base + 1, base + 2, base + 1, base + 3, base + 2);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  g.setIndex(idx);
  g.computeVertexNormals();
  return g;
}

// The road surface between the two edges, as one triangle strip.
function roadSurface(left, right, closed, z, from = 0, to = Infinity) {
  const n = Math.min(left.length, right.length);
  const segs = Math.min(closed ? n : n - 1, to);
  const pos = [];
  const idx = [];
  for (let i = from; i < segs; i++) {
    const j = (i + 1) % n;
    const a = pos.length / 3;
    pos.push(left[i][0], left[i][1], z, right[i][0], right[i][1], z);
    pos.push(left[j][0], left[j][1], z, right[j][0], right[j][1], z);
    idx.push(a, a + 1, a + 2, a + 1, a + 3, a + 2);
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  g.setIndex(idx);
  g.computeVertexNormals();
  return g;
}

function barricadeGeometry(polygon) {
  const shape = new THREE.Shape(polygon.map(([x, y]) => new THREE.Vector2(x, y)));
  return new THREE.ExtrudeGeometry(shape, { depth: BARRICADE_HEIGHT_M, bevelEnabled: false });
}

// Indexed geometries (position only), each with one colour, as one geometry with vertex colours.
function mergeColoured(parts) {
  const pos = [];
  const col = [];
  const idx = [];
  for (const [g, color] of parts) {
    const base = pos.length / 3;
    const p = g.getAttribute("position");
    for (let i = 0; i < p.count; i++) {
      pos.push(p.getX(i), p.getY(i), p.getZ(i));
      col.push(color.r, color.g, color.b);
    }
    if (g.index) for (let i = 0; i < g.index.count; i++) idx.push(base + g.index.getX(i));
    g.dispose();
  }
  const out = new THREE.BufferGeometry();
  out.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  out.setAttribute("color", new THREE.Float32BufferAttribute(col, 3));
  out.setIndex(idx);
  return out;
}

// Geometries with positions and normals, as one non-indexed geometry.
function mergePlain(geometries) {
  const pos = [];
  const nrm = [];
  for (const g0 of geometries) {
    const g = g0.index ? g0.toNonIndexed() : g0;
    pos.push(...g.getAttribute("position").array);
    nrm.push(...g.getAttribute("normal").array);
    if (g !== g0) g.dispose();
    g0.dispose();
  }
  const out = new THREE.BufferGeometry();
  out.setAttribute("position", new THREE.Float32BufferAttribute(pos, 3));
  out.setAttribute("normal", new THREE.Float32BufferAttribute(nrm, 3));
  return out;
}

function makeCar() {
  const car = new THREE.Group();
  const body = new THREE.Mesh(
    new THREE.BoxGeometry(CAR_LENGTH_M, CAR_WIDTH_M, CAR_HEIGHT_M * 0.55),
    new THREE.MeshLambertMaterial({ color: COLORS.car }),
  );
  body.position.z = CAR_HEIGHT_M * 0.275 + 0.15;
  const cabin = new THREE.Mesh(
    new THREE.BoxGeometry(CAR_LENGTH_M * 0.5, CAR_WIDTH_M * 0.85, CAR_HEIGHT_M * 0.45),
    new THREE.MeshLambertMaterial({ color: COLORS.cabin }),
  );
  cabin.position.set(-CAR_LENGTH_M * 0.08, 0, CAR_HEIGHT_M * 0.55 + 0.15 + CAR_HEIGHT_M * 0.2);
  car.add(body, cabin);
  return car;
}

// The colour MeshLambertMaterial gives a face whose normal is +z under these lights (three.js:
// diffuse / pi times the irradiance, in linear colour): a flat, level surface is one colour, so
// an unlit material of that colour draws the same pixels without per-pixel lighting.
function litFlatColor(hex, hemi, sun) {
  const up = new THREE.Vector3(0, 0, 1);
  const hemiDir = hemi.position.clone().normalize();
  const irradiance = hemi.groundColor.clone().lerp(hemi.color, 0.5 * up.dot(hemiDir) + 0.5);
  irradiance.multiplyScalar(hemi.intensity);
  const sunDir = sun.position.clone().sub(sun.target.position).normalize();
  irradiance.add(sun.color.clone().multiplyScalar(sun.intensity * Math.max(0, up.dot(sunDir))));
  return new THREE.Color(hex).multiply(irradiance).multiplyScalar(1 / Math.PI);
}

function wrapAngle(a) {
  return Math.atan2(Math.sin(a), Math.cos(a));
}

// The pose at time t of samples sorted by t (linear; heading the short way round).
export function interpolatePose(samples, t) {
  const n = samples.length;
  if (n === 0) return null;
  if (t <= samples[0].t) return { ...samples[0] };
  if (t >= samples[n - 1].t) return { ...samples[n - 1] };
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (samples[mid].t <= t) lo = mid;
    else hi = mid;
  }
  const a = samples[lo];
  const b = samples[hi];
  const u = b.t > a.t ? (t - a.t) / (b.t - a.t) : 0;
  return {
    t,
    x: a.x + (b.x - a.x) * u,
    y: a.y + (b.y - a.y) * u,
    heading_rad: a.heading_rad + wrapAngle(b.heading_rad - a.heading_rad) * u,
    speed_kmh: a.speed_kmh + (b.speed_kmh - a.speed_kmh) * u,
  };
}

export function createRoad3D(canvas, geometry, options = {}) {
  const cameraMode = options.camera || "chase";
  const renderer = new THREE.WebGLRenderer({
    canvas,
    antialias: options.antialias ?? false,
    preserveDrawingBuffer: options.preserveDrawingBuffer ?? false,
  });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, options.maxPixelRatio ?? 2));

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(COLORS.sky);
  scene.fog = new THREE.Fog(COLORS.sky, 250, 900);
  const camera = new THREE.PerspectiveCamera(62, 1, 0.3, 900);
  camera.up.set(0, 0, 1);
  const hemi = new THREE.HemisphereLight(0xffffff, 0x556644, 2.2);
  scene.add(hemi);
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(-300, -200, 500);
  scene.add(sun);
  // Flat surfaces: lit (Lambert) or unlit in their lit colour (the lines are unlit either way).
  const flatMaterial = (hex, side = THREE.FrontSide) => (options.flatUnlit
    ? new THREE.MeshBasicMaterial({ color: litFlatColor(hex, hemi, sun), side })
    : new THREE.MeshLambertMaterial({ color: hex, side }));

  const center = geometry.centerline;
  const closed = isClosed(center, geometry.step_m);
  let minX = Infinity;
  let minY = Infinity;
  let maxX = -Infinity;
  let maxY = -Infinity;
  for (const [x, y] of center) {
    minX = Math.min(minX, x);
    minY = Math.min(minY, y);
    maxX = Math.max(maxX, x);
    maxY = Math.max(maxY, y);
  }
  const ground = new THREE.Mesh(
    new THREE.PlaneGeometry(maxX - minX + 2 * GROUND_MARGIN_M, maxY - minY + 2 * GROUND_MARGIN_M),
    flatMaterial(COLORS.ground),
  );
  ground.position.set((minX + maxX) / 2, (minY + maxY) / 2, -0.05);
  scene.add(ground);

  // Edge lines sit just inside the edges; the normals point left of travel.
  const inset = (pts, sign) => {
    const nrm = normals(pts, closed);
    return pts.map(([x, y], i) => [
      x + sign * nrm[i][0] * EDGE_LINE_HALF_M * 1.5,
      y + sign * nrm[i][1] * EDGE_LINE_HALF_M * 1.5,
    ]);
  };
  const leftLine = inset(geometry.left_edge, -1);
  const rightLine = inset(geometry.right_edge, 1);
  const stepM = geometry.step_m || 2.0;
  const dashSamples = Math.max(1, Math.round(DASH_M / stepM));
  const dashed = (i) => Math.floor(i / dashSamples) % 2 === 0;
  const divider = geometry.lane_divider || center;
  const lineColor = new THREE.Color(COLORS.line);
  // The road surface and its three lines, each a function of the segment range [a, b).
  const pieces = [
    [(a, b) => roadSurface(geometry.left_edge, geometry.right_edge, closed, 0, a, b), COLORS.road],
    [(a, b) => ribbon(leftLine, EDGE_LINE_HALF_M, closed, 0.02, undefined, a, b), null],
    [(a, b) => ribbon(rightLine, EDGE_LINE_HALF_M, closed, 0.02, undefined, a, b), null],
    [(a, b) => ribbon(divider, DIVIDER_HALF_M, closed, 0.02, dashed, a, b), null],
  ];
  // The road in pieces of CHUNK_SEGMENTS, so that three.js culls what the camera cannot see.
  if (options.flatUnlit) {
    // One mesh per piece of road, coloured per vertex: a quarter of the draw calls.
    const roadColor = litFlatColor(COLORS.road, hemi, sun);
    const mat = new THREE.MeshBasicMaterial({ vertexColors: true, side: THREE.DoubleSide });
    for (let from = 0; from < center.length; from += CHUNK_SEGMENTS) {
      const parts = pieces.map(([make, hex]) => [make(from, from + CHUNK_SEGMENTS), hex === null ? lineColor : roadColor]);
      const g = mergeColoured(parts);
      if (g.index.count) scene.add(new THREE.Mesh(g, mat));
    }
  } else {
    const roadMat = flatMaterial(COLORS.road, THREE.DoubleSide);
    const lineMat = new THREE.MeshBasicMaterial({ color: COLORS.line, side: THREE.DoubleSide });
    for (const [make, hex] of pieces) {
      for (let from = 0; from < center.length; from += CHUNK_SEGMENTS) {
        const g = make(from, from + CHUNK_SEGMENTS);
        if (g.index && g.index.count) scene.add(new THREE.Mesh(g, hex === null ? lineMat : roadMat));
      }
    }
  }
  // Every barricade in one mesh: one draw call however many there are.
  const barricadeMat = new THREE.MeshLambertMaterial({ color: COLORS.barricade });
  const obstacles = geometry.obstacles || [];
  if (obstacles.length) scene.add(new THREE.Mesh(mergePlain(obstacles.map((o) => barricadeGeometry(o.polygon))), barricadeMat));

  const car = makeCar();
  scene.add(car);

  let pose = {
    x: center[0][0],
    y: center[0][1],
    heading_rad: (geometry.headings_rad || [0])[0],
    speed_kmh: 0,
  };
  let timeline = [];
  let maxPixels = options.maxPixels ?? null;

  function placeCamera() {
    const c = Math.cos(pose.heading_rad);
    const s = Math.sin(pose.heading_rad);
    if (cameraMode === "top") {
      camera.position.set(pose.x - c * 20, pose.y - s * 20, TOP_UP_M);
      camera.lookAt(pose.x + c * 10, pose.y + s * 10, 0);
    } else {
      camera.position.set(pose.x - c * CHASE_BACK_M, pose.y - s * CHASE_BACK_M, CHASE_UP_M);
      camera.lookAt(pose.x + c * CHASE_AHEAD_M, pose.y + s * CHASE_AHEAD_M, 0.8);
    }
  }

  const view = {
    canvas,
    scene,
    renderer,
    setPose(p) {
      pose = { ...pose, ...p };
      car.position.set(pose.x, pose.y, 0);
      car.rotation.set(0, 0, pose.heading_rad);
      placeCamera();
    },
    setTimeline(samples) {
      timeline = [...samples].sort((a, b) => a.t - b.t);
      if (timeline.length) view.setPose(timeline[0]);
    },
    showAt(t) {
      const p = interpolatePose(timeline, t);
      if (p) view.setPose(p);
      return p;
    },
    get pose() {
      return { ...pose };
    },
    get duration_s() {
      return timeline.length ? timeline[timeline.length - 1].t - timeline[0].t : 0;
    },
    render() {
      renderer.render(scene, camera);
    },
    /** A new cap on the drawn pixels (the drive page lowers it while frames are slow). */
    setMaxPixels(n) {
      maxPixels = n;
      view.resize();
    },
    get drawnPixels() {
      const size = renderer.getDrawingBufferSize(new THREE.Vector2());
      return size.x * size.y;
    },
    resize() {
      const w = Math.max(1, canvas.clientWidth);
      const h = Math.max(1, canvas.clientHeight);
      // Software WebGL costs per pixel: a cap on the drawn pixels keeps the frame rate up,
      // and the browser scales the picture to the canvas.
      const ratio = Math.min(window.devicePixelRatio || 1, options.maxPixelRatio ?? 2);
      const cap = maxPixels ? Math.sqrt(maxPixels / (w * h)) : Infinity;
      renderer.setPixelRatio(Math.min(ratio, cap));
      renderer.setSize(w, h, false);
      camera.aspect = w / h;
      camera.updateProjectionMatrix();
    },
    dispose() {
      scene.traverse((obj) => {
        if (obj.geometry) obj.geometry.dispose();
        if (obj.material) obj.material.dispose();
      });
      renderer.dispose();
    },
  };
  view.setPose(pose);
  view.resize();
  return view;
}
