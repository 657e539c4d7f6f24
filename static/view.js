// sdbd's additions to viser's 3D view (the live page, the offline HTML, the headless exports):
//
// 1. Sphere points drawn as lit spheres. The oldest chunks of a big pile are point clouds
//    (one vertex per sphere, instead of a mesh of 80 triangles): every point cloud whose node
//    name holds "_spheres_" gets a shader that draws each point as a sphere of the point's
//    radius (viser's point size is half the drawn diameter), with the normal, the depth and the
//    lighting of a mesh sphere: the scene's directional lights, three.js's Lambert diffuse and
//    GGX specular of a rough (1.0) standard material, the renderer's tone mapping and output
//    colour space. A sphere looks the same whether it is a mesh or a point. setOpacity(prefix,
//    value) ghosts the sphere points of the nodes under a name prefix.
//
// 2. Frames only when the view changed. viser's canvas renders on demand, plus a heartbeat
//    frame every second as a safety net; in software WebGL (no GPU) a frame of 10^5 spheres
//    takes seconds, so the heartbeat alone keeps a core busy while nothing changes. A frame of
//    the main camera is drawn only while the view is awake (AWAKE_MS after viser asked for a
//    frame, after a pointer, wheel or key event on the 3D view, or a resize), or when a
//    signature of the scene changed (camera, canvas, every object's visibility, pose, geometry
//    and texture versions, pending texture uploads). Events on the panels (a dropdown, a
//    slider) do not wake the view: what they change reaches it as a change of the scene. Other
//    renders (get_render() captures) always pass.
//
// 3. Frames within a time budget. A frame's time in software WebGL grows with the pixels its
//    spheres cover, so a frame drawn because something changed (the camera moves, spheres
//    arrive, colours change) is drawn at a pixel ratio that keeps it near TARGET_MS: each such
//    frame is waited for and timed, and the ratio follows (between MIN_RATIO and the screen's,
//    a pixel of the drawing buffer then covers several of the screen). Once nothing has changed
//    and the page has had no input for REST_MS, one frame is drawn at the screen's full
//    ratio. With a GPU the frames stay under the budget and the ratio stays the screen's. The
//    page's panels wait for the frame being drawn, so this is also what keeps them answering.
//    The camera messages to the server keep the canvas's size at the full ratio.
//
// window.__sdbdView counts the frames drawn and skipped and keeps the last frame's time and
// pixel ratio; measure(n) draws n frames at the current ratio, each waited for: the time a
// frame really takes, in ms. targetMs can be set (tests).
(function () {
  if (window.__sdbdView) return;
  var AWAKE_MS = 400;
  var TARGET_MS = 200;  // a frame drawn for a change takes about this long at most
  var REST_MS = 1500;  // no change and no input for this long: one frame at the full ratio
  var MIN_RATIO = 0.3;  // of the screen's pixel ratio
  var MAX_LIGHTS = 4;
  var MARKER = "_spheres_";
  var RADIUS = "_r";  // after the marker: "<name>_spheres_<k>_r<radius in scene units>"
  // the sprite is this much wider than the sphere at its centre's depth: an off-axis sphere's
  // outline (an ellipse, elongated by 1 / cos of its angle off the axis) stays inside it up to
  // 35 degrees off the axis
  var SPRITE = "1.25";
  var stats = { drawn: 0, skipped: 0, refined: 0, lastMs: 0, ratio: 0, awakeUntil: 0, inputAt: 0,
                installed: false, patched: 0, targetMs: TARGET_MS, canvas: null, opacity: {} };
  window.__sdbdView = stats;
  // the opacity of the sphere points under a node name prefix (viser's point clouds have none)
  stats.setOpacity = function (prefix, value) {
    stats.opacity[prefix] = value;
    if (window.__viserMutable && typeof window.__viserMutable.requestRender === "function") {
      window.__viserMutable.requestRender();
    }
  };

  function wake() {
    stats.awakeUntil = performance.now() + AWAKE_MS;
  }
  function input(event) {
    stats.inputAt = performance.now();
    var onView = !stats.canvas || event.target === stats.canvas || event.type === "resize"
      || (event.type.slice(0, 3) === "key" && document.activeElement === document.body);
    if (onView) wake();
  }
  ["pointerdown", "pointermove", "pointerup", "wheel", "keydown", "keyup", "resize"].forEach(function (name) {
    window.addEventListener(name, input, { capture: true, passive: true });
  });

  // ---- sphere points -------------------------------------------------------------------------

  var VERTEX = [
    "precision highp float;",
    "varying vec3 vColor;",
    "varying vec3 vCentre;",  // the sphere's centre, view space
    "varying float vRadius;",
    "uniform float sdbdRadius;",  // the spheres' radius, world units
    "uniform float sdbdUnitsPerPixel;",  // tan(fov / 2) / canvas height in pixels
    "void main() {",
    "  vColor = color;",
    "  vec4 centre = modelViewMatrix * vec4(position, 1.0);",
    "  vCentre = centre.xyz;",
    "  vRadius = sdbdRadius;",
    "  gl_Position = projectionMatrix * centre;",
    "  gl_PointSize = " + SPRITE + " * sdbdRadius / (sdbdUnitsPerPixel * -centre.z);",  // > the diameter in pixels
    "}",
  ].join("\n");

  var FRAGMENT = [
    "precision highp float;",
    "varying vec3 vColor;",
    "varying vec3 vCentre;",
    "varying float vRadius;",
    "uniform mat4 projectionMatrix;",  // (three.js declares it for the vertex shader only)
    "uniform int sdbdLights;",
    "uniform vec3 sdbdLightDirection[" + MAX_LIGHTS + "];",  // towards the light, view space
    "uniform vec3 sdbdLightColour[" + MAX_LIGHTS + "];",  // colour x intensity, linear
    "uniform float sdbdOpacity;",
    "void main() {",
    // the pixel's ray from the eye, through the point of the sprite's plane (at the centre's
    // depth) it shows, meets the sphere first at `surface`
    "  vec2 p = (gl_PointCoord * 2.0 - 1.0) * " + SPRITE + ";",
    "  p.y = -p.y;",
    "  vec3 ray = normalize(vCentre + vec3(p * vRadius, 0.0));",
    "  float along = dot(ray, vCentre);",
    "  float miss = along * along - dot(vCentre, vCentre) + vRadius * vRadius;",
    "  if (miss < 0.0) discard;",
    "  vec3 surface = (along - sqrt(miss)) * ray;",
    "  vec3 n = (surface - vCentre) / vRadius;",
    "  vec3 v = -ray;",
    "  vec3 colour = vec3(0.0);",
    "  for (int i = 0; i < " + MAX_LIGHTS + "; i++) {",
    "    if (i >= sdbdLights) break;",
    "    vec3 l = sdbdLightDirection[i];",
    "    float nl = max(dot(n, l), 0.0);",
    "    vec3 h = normalize(l + v);",
    "    float nv = max(dot(n, v), 1e-4);",
    "    float vh = max(dot(v, h), 0.0);",
    "    float fresnel = 0.04 + 0.96 * pow(1.0 - vh, 5.0);",  // Schlick, F0 = 0.04
    "    float specular = fresnel * 0.5 / (nl + nv) / 3.14159265;",  // GGX, roughness 1
    "    colour += nl * sdbdLightColour[i] * (vColor / 3.14159265 + specular);",
    "  }",
    "  gl_FragColor = vec4(colour, sdbdOpacity);",
    "  #include <tonemapping_fragment>",
    "  #include <colorspace_fragment>",
    // the depth of the surface: the point's own (its centre's, as the rasteriser computes it
    // for a mesh) plus the difference of the two, exact in float (a depth computed from the
    // projection in the shader loses ~1e-5 near 1, more than the gap between touching spheres)
    "  gl_FragDepth = gl_FragCoord.z + 0.5 * projectionMatrix[3][2] * (surface.z - vCentre.z) / (surface.z * vCentre.z);",
    "}",
  ].join("\n");

  function patch(points) {
    var material = points.material;
    if (!material || material.__sdbdSpheres || !material.uniforms || !material.uniforms.scale) return;
    material.vertexShader = VERTEX;
    material.fragmentShader = FRAGMENT;
    material.vertexColors = true;
    material.fog = false;
    material.uniforms.sdbdRadius = { value: 0 };
    material.uniforms.sdbdUnitsPerPixel = { value: 1 };
    material.uniforms.sdbdLights = { value: 0 };
    material.uniforms.sdbdLightDirection = { value: new Float32Array(3 * MAX_LIGHTS) };
    material.uniforms.sdbdLightColour = { value: new Float32Array(3 * MAX_LIGHTS) };
    material.uniforms.sdbdOpacity = { value: 1 };
    material.__sdbdSpheres = true;
    material.needsUpdate = true;
    stats.patched += 1;
  }

  function spherePoints(mutable) {
    var found = [];
    var nodes = mutable.nodeRefFromName || {};
    for (var name in nodes) {
      if (name.indexOf(MARKER) < 0 || !nodes[name]) continue;
      nodes[name].traverse(function (object) {
        if (object.isPoints) found.push({ object: object, name: name, radius: parseFloat(name.split(RADIUS)[1]) });
      });
    }
    return found;
  }

  function lights(scene, camera, into) {
    var count = 0;
    var towards = camera.position.clone();  // a Vector3 of this page's three.js
    var target = camera.position.clone();
    camera.updateMatrixWorld();
    scene.traverse(function (light) {
      if (!light.isDirectionalLight || !light.visible || count >= MAX_LIGHTS) return;
      light.updateMatrixWorld();
      light.target.updateMatrixWorld();
      towards.setFromMatrixPosition(light.matrixWorld);
      target.setFromMatrixPosition(light.target.matrixWorld);
      towards.sub(target).transformDirection(camera.matrixWorldInverse);
      into.direction.set([towards.x, towards.y, towards.z], 3 * count);
      into.colour.set([light.color.r * light.intensity, light.color.g * light.intensity,
                       light.color.b * light.intensity], 3 * count);
      count += 1;
    });
    return count;
  }

  function prepareSpheres(mutable, camera, gl) {
    // the spheres' radius is in their node's name (viser's point size, a uniform it updates
    // for the main camera only, is no measure for captures or a new pixel ratio)
    var points = spherePoints(mutable);
    if (!points.length) return;
    var unitsPerPixel = Math.tan((camera.fov * Math.PI) / 360) / gl.domElement.height;
    var light = { direction: new Float32Array(3 * MAX_LIGHTS), colour: new Float32Array(3 * MAX_LIGHTS) };
    var count = lights(mutable.scene, camera, light);
    points.forEach(function (found) {
      var object = found.object;
      patch(object);
      var uniforms = object.material.uniforms;
      if (!object.material.__sdbdSpheres) return;
      uniforms.sdbdRadius.value = found.radius;
      uniforms.sdbdUnitsPerPixel.value = unitsPerPixel;
      uniforms.sdbdLights.value = count;
      uniforms.sdbdLightDirection.value.set(light.direction);
      uniforms.sdbdLightColour.value.set(light.colour);
      var opacity = 1;  // a ghosted pile's (setOpacity)
      for (var prefix in stats.opacity) {
        if (found.name.indexOf(prefix) === 0) opacity = stats.opacity[prefix];
      }
      if (uniforms.sdbdOpacity.value !== opacity) {
        uniforms.sdbdOpacity.value = opacity;
        object.material.opacity = opacity;  // (the frames' signature reads it)
        object.material.transparent = opacity < 1;
        object.material.depthWrite = opacity >= 1;
      }
    });
  }

  // ---- frames only on change -----------------------------------------------------------------

  function versions(value, out) {
    if (!value || typeof value !== "object") return;
    if (value.isTexture || value.isBufferAttribute || value.isInterleavedBufferAttribute) {
      out.push(value.version);
      if (value._needsUpdate === true || value.needsUpdate === true) out.push(Math.random());
    }
  }

  function signature(scene, camera, gl) {
    var out = [gl.domElement.width, gl.domElement.height];
    camera.updateMatrixWorld();
    Array.prototype.push.apply(out, camera.matrixWorld.elements);
    Array.prototype.push.apply(out, camera.projectionMatrix.elements);
    scene.traverse(function (object) {
      out.push(object.id, object.visible ? 1 : 0);
      Array.prototype.push.apply(out, object.matrixWorld.elements);
      if (object.count !== undefined) out.push(object.count);
      var geometry = object.geometry;
      if (geometry) {
        out.push(geometry.id);
        if (geometry.index) versions(geometry.index, out);
        for (var key in geometry.attributes) versions(geometry.attributes[key], out);
        if (geometry.drawRange) out.push(geometry.drawRange.start, geometry.drawRange.count);
      }
      var materials = Array.isArray(object.material) ? object.material : object.material ? [object.material] : [];
      materials.forEach(function (m) { out.push(m.id, m.version, m.opacity, m.visible ? 1 : 0); });
      for (var name in object) {
        if (name.slice(-7) === "Texture") versions(object[name], out);
      }
    });
    return out.join(",");
  }

  function install() {
    var mutable = window.__viserMutable;
    var scene = mutable && mutable.scene;
    var root = scene && scene.__r3f && scene.__r3f.root;
    if (!root || !mutable.camera || typeof mutable.requestRender !== "function") return setTimeout(install, 200);
    var gl = root.getState().gl;
    var render = gl.render.bind(gl);
    var request = mutable.requestRender;
    mutable.requestRender = function () {
      wake();
      return request.apply(this, arguments);
    };
    var context = gl.getContext();
    var pixel = new Uint8Array(4);
    var last = null;
    var changedAt = 0;
    var screen = function () { return window.devicePixelRatio || 1; };
    var interactive = screen();  // the pixel ratio of frames drawn for a change

    function setRatio(ratio, camera) {  // true if it changed (the sizes of the sphere points follow)
      if (Math.abs(gl.getPixelRatio() - ratio) <= 1e-6) return false;
      gl.setPixelRatio(ratio);
      prepareSpheres(mutable, camera, gl);
      return true;
    }
    function clampRatio(ratio, full) {
      return Math.min(Math.max(ratio, MIN_RATIO * full), full);
    }

    function drawAt(ratio, camera, timed) {  // true if the pixel ratio changed
      var changed = setRatio(ratio, camera);
      var t0 = performance.now();
      render(mutable.scene, camera);
      if (timed) context.readPixels(0, 0, 1, 1, context.RGBA, context.UNSIGNED_BYTE, pixel);  // waits for the frame
      stats.lastMs = performance.now() - t0;
      stats.ratio = ratio;
      stats.drawn += 1;
      return changed;
    }

    gl.render = function (target, camera) {
      prepareSpheres(mutable, camera, gl);
      var full = screen();
      if (target !== mutable.scene || camera !== mutable.camera || gl.getRenderTarget() !== null) {
        // a capture (get_render) drawn on the page's canvas at its own size: at full resolution
        if (gl.getRenderTarget() === null && gl.getPixelRatio() < full) setRatio(full, camera);
        return render(target, camera);
      }
      var now = performance.now();
      var key = signature(target, camera, gl);
      var resized;  // the drawing buffer's size is in the signature
      if (key !== last || now <= stats.awakeUntil) {
        changedAt = now;
        interactive = clampRatio(interactive, full);
        // waited for when it may be slow (with a GPU, one in 30 checks that it stays fast)
        var timed = interactive < full || stats.lastMs > stats.targetMs / 8 || stats.drawn % 30 === 0;
        resized = drawAt(interactive, camera, timed);
        if (timed && (stats.lastMs > stats.targetMs || interactive < full)) {
          // time ~ pixels ~ ratio^2: aim a little under the budget, move by at most 2x a frame
          var step = Math.sqrt((0.8 * stats.targetMs) / Math.max(stats.lastMs, 1));
          interactive = clampRatio(interactive * Math.min(Math.max(step, 0.5), 2), full);
        }
      } else if (gl.getPixelRatio() < full && now - Math.max(changedAt, stats.inputAt) >= REST_MS) {
        resized = drawAt(full, camera, false);  // at rest: the whole resolution, once
        stats.refined += 1;
      } else {
        stats.skipped += 1;
        return;
      }
      last = resized ? signature(target, camera, gl) : key;
    };
    stats.measure = function (n, ratio) {  // ratio: the screen's times this (default: as it is)
      var times = [];
      for (var k = 0; k < n; k++) {
        prepareSpheres(mutable, mutable.camera, gl);
        drawAt(ratio ? ratio * screen() : gl.getPixelRatio(), mutable.camera, true);
        times.push(stats.lastMs);
      }
      return times;
    };
    // the server sizes PNGs and frames views by the canvas's pixels that viser's camera messages
    // report: report those of the full ratio, whatever ratio the last frame was drawn at
    var post = Worker.prototype.postMessage;
    Worker.prototype.postMessage = function (data) {
      var message = data && data.message;
      if (message && message.type === "ViewerCameraMessage") {
        var size = gl.getSize({ set: function (x, y) { this.x = x; this.y = y; return this; } });
        message.image_width = Math.floor(size.x * screen());
        message.image_height = Math.floor(size.y * screen());
      }
      return post.apply(this, arguments);
    };
    stats.canvas = gl.domElement;
    stats.installed = true;
    wake();
    request();
  }
  install();
})();
