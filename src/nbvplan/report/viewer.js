/* nbvplan report viewer: a small WebGL viewer for the report's mesh and cameras.
 *
 * Reads the JSON in <script id="nbvplan-data"> (written by nbvplan/report/html.py); needs no
 * network and no library. Coordinates are the mesh's local ENU frame (x east, y north, z up),
 * metres, minus data.centreM so that float32 keeps millimetres. Buffers are base64 of
 * little-endian arrays (every browser's typed arrays are little-endian on the machines that
 * run them).
 *
 * Controls: drag turns the view around its target, right-drag or shift-drag moves the target,
 * the wheel zooms; a click (a press that barely moves) picks the camera whose centre is nearest
 * on screen. Tests find cameras through window.nbvplanViewer (see the end of this file).
 */
(function () {
  "use strict";

  const INITIAL_RGB = [0.15, 0.45, 1.0];
  const PLANNED_RGB = [0.1, 0.79, 0.2];
  const SELECTED_RGB = [1.0, 0.85, 0.0];
  const ROUTE_RGB = [1.0, 0.3, 0.8];
  const POINT_SIZE_PX = 9;
  const SELECTED_POINT_SIZE_PX = 14;
  const PICK_RADIUS_PX = 14;
  const CLICK_SLOP_PX = 5;
  const FIELD_OF_VIEW_RAD = (45 * Math.PI) / 180;
  // Light from the south-west and above, as the simulator's renders; both faces of a leaf alike.
  const LIGHT = normalize([-0.35, -0.45, 0.82]);

  const data = JSON.parse(document.getElementById("nbvplan-data").textContent);
  const canvas = document.getElementById("nbvplan-canvas");
  const info = {
    title: document.getElementById("nbvplan-info-title"),
    hint: document.getElementById("nbvplan-info-hint"),
    fields: document.getElementById("nbvplan-info-fields"),
    render: document.getElementById("nbvplan-info-render"),
  };

  // --- small vector and matrix helpers (column-major 4x4, as WebGL wants) -----------------

  function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
  function add(a, b) { return [a[0] + b[0], a[1] + b[1], a[2] + b[2]]; }
  function scale(a, s) { return [a[0] * s, a[1] * s, a[2] * s]; }
  function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
  function cross(a, b) {
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  }
  function normalize(a) { const n = Math.hypot(a[0], a[1], a[2]) || 1; return scale(a, 1 / n); }

  function perspective(fovy, aspect, near, far) {
    const f = 1 / Math.tan(fovy / 2), nf = 1 / (near - far);
    return [f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) * nf, -1,
      0, 0, 2 * far * near * nf, 0];
  }

  function lookAt(eye, target, up) {
    const z = normalize(sub(eye, target)), x = normalize(cross(up, z)), y = cross(z, x);
    return [x[0], y[0], z[0], 0, x[1], y[1], z[1], 0, x[2], y[2], z[2], 0,
      -dot(x, eye), -dot(y, eye), -dot(z, eye), 1];
  }

  function multiply(a, b) {
    const out = new Array(16);
    for (let col = 0; col < 4; col++) {
      for (let row = 0; row < 4; row++) {
        let sum = 0;
        for (let k = 0; k < 4; k++) sum += a[k * 4 + row] * b[col * 4 + k];
        out[col * 4 + row] = sum;
      }
    }
    return out;
  }

  function base64Bytes(text) {
    const binary = atob(text);
    const bytes = new Uint8Array(binary.length);
    for (let i = 0; i < binary.length; i++) bytes[i] = binary.charCodeAt(i);
    return bytes;
  }

  // --- mesh ----------------------------------------------------------------------------------

  const positions = new Float32Array(base64Bytes(data.mesh.positions).buffer);
  const indices = new Uint32Array(base64Bytes(data.mesh.indices).buffer);

  /** Area-weighted vertex normals, (V * 3) floats; straight up where a vertex has no face. */
  function vertexNormals() {
    const normals = new Float32Array(positions.length);
    for (let f = 0; f < indices.length; f += 3) {
      const a = indices[f] * 3, b = indices[f + 1] * 3, c = indices[f + 2] * 3;
      const ab = [positions[b] - positions[a], positions[b + 1] - positions[a + 1],
        positions[b + 2] - positions[a + 2]];
      const ac = [positions[c] - positions[a], positions[c + 1] - positions[a + 1],
        positions[c + 2] - positions[a + 2]];
      let n = cross(ab, ac);
      // Leaves face any way: orient each face upwards so neighbours do not cancel out.
      if (n[2] < 0) n = scale(n, -1);
      for (const v of [a, b, c]) {
        normals[v] += n[0]; normals[v + 1] += n[1]; normals[v + 2] += n[2];
      }
    }
    for (let v = 0; v < normals.length; v += 3) {
      const length = Math.hypot(normals[v], normals[v + 1], normals[v + 2]);
      if (length > 0) {
        normals[v] /= length; normals[v + 1] /= length; normals[v + 2] /= length;
      } else {
        normals[v + 2] = 1;
      }
    }
    return normals;
  }

  /** Centre and radius (metres) of the box around the mesh and the camera centres. */
  function sceneBounds() {
    const lower = [Infinity, Infinity, Infinity], upper = [-Infinity, -Infinity, -Infinity];
    function grow(x, y, z) {
      lower[0] = Math.min(lower[0], x); lower[1] = Math.min(lower[1], y);
      lower[2] = Math.min(lower[2], z);
      upper[0] = Math.max(upper[0], x); upper[1] = Math.max(upper[1], y);
      upper[2] = Math.max(upper[2], z);
    }
    for (let i = 0; i < positions.length; i += 3) {
      grow(positions[i], positions[i + 1], positions[i + 2]);
    }
    for (const camera of data.cameras) grow(...camera.frustum[0]);
    if (lower[0] > upper[0]) return { centre: [0, 0, 0], radius: 1 };
    return { centre: scale(add(lower, upper), 0.5),
      radius: Math.max(Math.hypot(...sub(upper, lower)) / 2, 1) };
  }

  // --- state ---------------------------------------------------------------------------------

  const bounds = sceneBounds();
  const radius = bounds.radius;
  const state = { viewSet: 0, selected: -1, showInitial: true, showRoute: true };

  /** Looks at the whole scene from the south-south-west, 35 degrees above the horizon. */
  function resetView() {
    state.target = bounds.centre.slice();
    state.distance = (0.9 * radius) / Math.sin(FIELD_OF_VIEW_RAD / 2);
    state.azimuth = (200 * Math.PI) / 180;
    state.elevation = (35 * Math.PI) / 180;
  }
  resetView();

  function eyePosition() {
    const c = Math.cos(state.elevation);
    return add(state.target, scale([c * Math.sin(state.azimuth), c * Math.cos(state.azimuth),
      Math.sin(state.elevation)], state.distance));
  }

  function viewProjection() {
    const aspect = canvas.width / Math.max(canvas.height, 1);
    const near = Math.max(state.distance * 0.01, 0.01);
    const far = state.distance + 4 * radius;
    return multiply(perspective(FIELD_OF_VIEW_RAD, aspect, near, far),
      lookAt(eyePosition(), state.target, [0, 0, 1]));
  }

  function cameraVisible(i) {
    const camera = data.cameras[i];
    return camera.viewSet === state.viewSet || (camera.viewSet < 0 && state.showInitial);
  }

  // --- WebGL ---------------------------------------------------------------------------------

  // WebGL 2 draws Uint32 indices natively; WebGL 1 needs the (ubiquitous) extension.
  const gl2 = canvas.getContext("webgl2", { antialias: true });
  const gl = gl2 || canvas.getContext("webgl", { antialias: true });
  if (!gl || (!gl2 && !gl.getExtension("OES_element_index_uint"))) {
    const message = document.createElement("p");
    message.className = "error";
    message.textContent = "This browser cannot show the 3D view (no WebGL); the tables below " +
      "have every camera.";
    canvas.replaceWith(message);
    return;
  }

  function compile(vertexSource, fragmentSource) {
    const program = gl.createProgram();
    for (const [type, source] of [[gl.VERTEX_SHADER, vertexSource],
      [gl.FRAGMENT_SHADER, fragmentSource]]) {
      const shader = gl.createShader(type);
      gl.shaderSource(shader, source);
      gl.compileShader(shader);
      if (!gl.getShaderParameter(shader, gl.COMPILE_STATUS)) {
        throw new Error(gl.getShaderInfoLog(shader));
      }
      gl.attachShader(program, shader);
    }
    gl.linkProgram(program);
    if (!gl.getProgramParameter(program, gl.LINK_STATUS)) {
      throw new Error(gl.getProgramInfoLog(program));
    }
    return program;
  }

  const meshProgram = compile(`
    attribute vec3 aPosition; attribute vec3 aNormal; attribute vec3 aColor;
    uniform mat4 uViewProjection; uniform vec3 uLight;
    varying vec3 vColor;
    void main() {
      vColor = aColor * (0.45 + 0.55 * abs(dot(aNormal, uLight)));
      gl_Position = uViewProjection * vec4(aPosition, 1.0);
    }`, `
    precision mediump float;
    varying vec3 vColor;
    void main() { gl_FragColor = vec4(vColor, 1.0); }`);

  const overlayProgram = compile(`
    attribute vec3 aPosition; attribute vec3 aColor; attribute float aSize;
    uniform mat4 uViewProjection;
    varying vec3 vColor;
    void main() {
      vColor = aColor;
      gl_PointSize = aSize;
      gl_Position = uViewProjection * vec4(aPosition, 1.0);
    }`, `
    precision mediump float;
    uniform bool uRound;
    varying vec3 vColor;
    void main() {
      if (uRound) {
        vec2 p = gl_PointCoord - 0.5;
        if (dot(p, p) > 0.25) discard;
      }
      gl_FragColor = vec4(vColor, 1.0);
    }`);

  function buffer(target, array) {
    const handle = gl.createBuffer();
    gl.bindBuffer(target, handle);
    gl.bufferData(target, array, gl.STATIC_DRAW);
    return handle;
  }

  const meshBuffers = {
    position: buffer(gl.ARRAY_BUFFER, positions),
    normal: buffer(gl.ARRAY_BUFFER, vertexNormals()),
    colors: data.viewSets.map((set) => buffer(gl.ARRAY_BUFFER, base64Bytes(set.colors))),
    index: buffer(gl.ELEMENT_ARRAY_BUFFER, indices),
  };
  const overlayBuffers = { position: gl.createBuffer(), color: gl.createBuffer(),
    size: gl.createBuffer() };

  function attribute(program, name, handle, size, type, normalized) {
    const location = gl.getAttribLocation(program, name);
    gl.bindBuffer(gl.ARRAY_BUFFER, handle);
    gl.enableVertexAttribArray(location);
    gl.vertexAttribPointer(location, size, type || gl.FLOAT, !!normalized, 0, 0);
    return location;
  }

  function drawMesh(matrix) {
    gl.useProgram(meshProgram);
    gl.uniformMatrix4fv(gl.getUniformLocation(meshProgram, "uViewProjection"), false, matrix);
    gl.uniform3fv(gl.getUniformLocation(meshProgram, "uLight"), LIGHT);
    const used = [
      attribute(meshProgram, "aPosition", meshBuffers.position, 3),
      attribute(meshProgram, "aNormal", meshBuffers.normal, 3),
      attribute(meshProgram, "aColor", meshBuffers.colors[state.viewSet], 3,
        gl.UNSIGNED_BYTE, true),
    ];
    gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, meshBuffers.index);
    gl.enable(gl.DEPTH_TEST);
    gl.drawElements(gl.TRIANGLES, indices.length, gl.UNSIGNED_INT, 0);
    used.forEach((location) => gl.disableVertexAttribArray(location));
  }

  /** Draws points or line segments, (n * 3) positions and colours, sizes per point. */
  function drawOverlay(matrix, mode, points, colors, sizes) {
    if (points.length === 0) return;
    gl.useProgram(overlayProgram);
    gl.uniformMatrix4fv(gl.getUniformLocation(overlayProgram, "uViewProjection"), false,
      matrix);
    gl.uniform1i(gl.getUniformLocation(overlayProgram, "uRound"), mode === gl.POINTS ? 1 : 0);
    gl.bindBuffer(gl.ARRAY_BUFFER, overlayBuffers.position);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(points), gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, overlayBuffers.color);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(colors), gl.DYNAMIC_DRAW);
    gl.bindBuffer(gl.ARRAY_BUFFER, overlayBuffers.size);
    gl.bufferData(gl.ARRAY_BUFFER, new Float32Array(sizes), gl.DYNAMIC_DRAW);
    const used = [
      attribute(overlayProgram, "aPosition", overlayBuffers.position, 3),
      attribute(overlayProgram, "aColor", overlayBuffers.color, 3),
      attribute(overlayProgram, "aSize", overlayBuffers.size, 1),
    ];
    // Cameras and the route stay visible through the canopy: that is where a reader looks.
    gl.disable(gl.DEPTH_TEST);
    gl.drawArrays(mode, 0, points.length / 3);
    used.forEach((location) => gl.disableVertexAttribArray(location));
  }

  function cameraColor(i) {
    if (i === state.selected) return SELECTED_RGB;
    return data.cameras[i].role === "initial" ? INITIAL_RGB : PLANNED_RGB;
  }

  function drawOverlays(matrix) {
    const lines = [], lineColors = [];
    const dots = [], dotColors = [], dotSizes = [];
    function segment(a, b, color) { lines.push(...a, ...b); lineColors.push(...color, ...color); }
    const order = [];
    for (let i = 0; i < data.cameras.length; i++) if (cameraVisible(i)) order.push(i);
    // The selected camera last, so that it is drawn on top.
    order.sort((a, b) => (a === state.selected) - (b === state.selected));
    for (const i of order) {
      const f = data.cameras[i].frustum, color = cameraColor(i);
      for (let c = 1; c <= 4; c++) {
        segment(f[0], f[c], color);
        segment(f[c], f[(c % 4) + 1], color);
      }
      dots.push(...f[0]);
      dotColors.push(...color);
      dotSizes.push(i === state.selected ? SELECTED_POINT_SIZE_PX : POINT_SIZE_PX);
    }
    const route = data.viewSets[state.viewSet].route;
    if (state.showRoute && route) {
      for (let w = 0; w + 1 < route.length; w++) segment(route[w], route[w + 1], ROUTE_RGB);
    }
    const ratio = window.devicePixelRatio || 1;
    drawOverlay(matrix, gl.LINES, lines, lineColors, new Array(lines.length / 3).fill(1));
    drawOverlay(matrix, gl.POINTS, dots, dotColors, dotSizes.map((s) => s * ratio));
  }

  let drawPending = false;
  function draw() {
    drawPending = false;
    resizeCanvas();
    gl.viewport(0, 0, canvas.width, canvas.height);
    gl.clearColor(0.125, 0.149, 0.18, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    const matrix = viewProjection();
    drawMesh(matrix);
    drawOverlays(matrix);
  }

  function requestDraw() {
    if (!drawPending) {
      drawPending = true;
      requestAnimationFrame(draw);
    }
  }

  function resizeCanvas() {
    const ratio = window.devicePixelRatio || 1;
    const width = Math.round(canvas.clientWidth * ratio);
    const height = Math.round(canvas.clientHeight * ratio);
    if (canvas.width !== width || canvas.height !== height) {
      canvas.width = width;
      canvas.height = height;
    }
  }

  // --- picking and the info panel ------------------------------------------------------------

  /** Where camera i's centre is on screen, in viewport CSS pixels (for clicks). */
  function cameraScreenPosition(i) {
    const p = data.cameras[i].frustum[0], m = viewProjection();
    const clip = [0, 1, 2, 3].map((r) => m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] +
      m[12 + r]);
    const rect = canvas.getBoundingClientRect();
    const x = rect.left + ((clip[0] / clip[3] + 1) / 2) * rect.width;
    const y = rect.top + ((1 - clip[1] / clip[3]) / 2) * rect.height;
    const onCanvas = clip[3] > 0 && x >= rect.left && x <= rect.right && y >= rect.top &&
      y <= rect.bottom;
    return { x, y, visible: onCanvas && cameraVisible(i) };
  }

  function pick(clientX, clientY) {
    let best = -1, bestDistance = PICK_RADIUS_PX;
    for (let i = 0; i < data.cameras.length; i++) {
      const position = cameraScreenPosition(i);
      if (!position.visible) continue;
      const distance = Math.hypot(position.x - clientX, position.y - clientY);
      if (distance <= bestDistance) { best = i; bestDistance = distance; }
    }
    return best;
  }

  function showInfo(i) {
    const camera = data.cameras[i];
    info.title.textContent = camera.name + (camera.role === "initial" ? " (initial)" :
      ` (${camera.setName})`);
    info.hint.hidden = true;
    info.fields.replaceChildren();
    for (const [label, text] of camera.fields) {
      const term = document.createElement("dt"), value = document.createElement("dd");
      term.textContent = label;
      value.textContent = text;
      info.fields.append(term, value);
    }
    if (camera.render) {
      info.render.src = "data:image/png;base64," + camera.render;
      info.render.hidden = false;
    } else {
      info.render.removeAttribute("src");
      info.render.hidden = true;
    }
  }

  function selectCamera(i) {
    const camera = data.cameras[i];
    if (camera.viewSet >= 0 && camera.viewSet !== state.viewSet) selectViewSet(camera.viewSet);
    if (camera.viewSet < 0 && !state.showInitial) {
      state.showInitial = true;
      document.getElementById("nbvplan-show-initial").checked = true;
    }
    state.selected = i;
    showInfo(i);
    document.querySelectorAll("#nbvplan-cameras tbody tr").forEach((row) => {
      row.classList.toggle("selected", Number(row.dataset.camera) === i);
    });
    requestDraw();
  }

  function selectViewSet(index) {
    state.viewSet = index;
    const picker = document.getElementById("nbvplan-view-set");
    if (picker) picker.value = String(index);
    if (state.selected >= 0 && !cameraVisible(state.selected)) state.selected = -1;
    requestDraw();
  }

  // --- input ---------------------------------------------------------------------------------

  let drag = null;
  canvas.addEventListener("contextmenu", (event) => event.preventDefault());
  canvas.addEventListener("pointerdown", (event) => {
    canvas.setPointerCapture(event.pointerId);
    drag = { x: event.clientX, y: event.clientY, startX: event.clientX, startY: event.clientY,
      pan: event.button === 2 || event.shiftKey };
  });
  canvas.addEventListener("pointermove", (event) => {
    if (!drag) return;
    const dx = event.clientX - drag.x, dy = event.clientY - drag.y;
    drag.x = event.clientX;
    drag.y = event.clientY;
    if (drag.pan) {
      const eye = eyePosition();
      const forward = normalize(sub(state.target, eye));
      const right = normalize(cross(forward, [0, 0, 1]));
      const up = cross(right, forward);
      const metresPerPixel = (2 * state.distance * Math.tan(FIELD_OF_VIEW_RAD / 2)) /
        canvas.clientHeight;
      state.target = add(state.target, add(scale(right, -dx * metresPerPixel),
        scale(up, dy * metresPerPixel)));
    } else {
      state.azimuth += dx * 0.006;
      state.elevation = Math.min(Math.max(state.elevation + dy * 0.006, -1.5), 1.55);
    }
    requestDraw();
  });
  canvas.addEventListener("pointerup", (event) => {
    if (!drag) return;
    const moved = Math.hypot(event.clientX - drag.startX, event.clientY - drag.startY);
    drag = null;
    if (moved <= CLICK_SLOP_PX) {
      const i = pick(event.clientX, event.clientY);
      if (i >= 0) selectCamera(i);
    }
  });
  canvas.addEventListener("wheel", (event) => {
    event.preventDefault();
    state.distance = Math.min(Math.max(state.distance * Math.exp(event.deltaY * 0.0015),
      radius * 0.02), radius * 20);
    requestDraw();
  }, { passive: false });
  window.addEventListener("resize", requestDraw);

  const picker = document.getElementById("nbvplan-view-set");
  if (picker) picker.addEventListener("change", () => selectViewSet(Number(picker.value)));
  document.getElementById("nbvplan-show-initial").addEventListener("change", (event) => {
    state.showInitial = event.target.checked;
    if (state.selected >= 0 && !cameraVisible(state.selected)) state.selected = -1;
    requestDraw();
  });
  document.getElementById("nbvplan-show-route").addEventListener("change", (event) => {
    state.showRoute = event.target.checked;
    requestDraw();
  });
  document.getElementById("nbvplan-reset").addEventListener("click", () => {
    resetView();
    requestDraw();
  });
  document.querySelectorAll("#nbvplan-cameras tbody tr").forEach((row) => {
    row.addEventListener("click", () => {
      selectCamera(Number(row.dataset.camera));
      canvas.scrollIntoView({ behavior: "smooth", block: "center" });
    });
  });

  draw();

  /** For tests and scripts: find cameras on screen, select them, read the state. */
  window.nbvplanViewer = {
    ready: true,
    cameraCount: data.cameras.length,
    cameraNames: () => data.cameras.map((camera) => camera.name),
    cameraScreenPosition,
    selectCamera,
    selectViewSet,
    selectedCamera: () => state.selected,
    redraw: draw,
  };
})();
