// sdbd's additions to viser's 3D view (the live page, the offline HTML, the headless exports):
//
// 1. Sphere points drawn as lit spheres. The oldest chunks of a big pile are point clouds
//    (one vertex per sphere, instead of a mesh of 80 triangles): every point cloud whose node
//    name holds "_spheres_" gets a shader that draws each point as a sphere of the point's
//    radius (viser's point size is half the drawn diameter), with the normal, the depth and the
//    lighting of a mesh sphere: the scene's directional lights, three.js's Lambert diffuse and
//    GGX specular of a rough (1.0) standard material, the renderer's tone mapping and output
//    colour space. A sphere looks the same whether it is a mesh or a point.
//
// 2. Frames only when the view changed. viser's canvas renders on demand, plus a heartbeat
//    frame every second as a safety net; in software WebGL (no GPU) a frame of 10^5 spheres
//    takes seconds, so the heartbeat alone keeps a core busy while nothing changes. A frame of
//    the main camera is drawn only while the view is awake (AWAKE_MS after viser asked for a
//    frame, after a pointer, wheel or key event, or a resize), or when a signature of the scene
//    changed (camera, canvas, every object's visibility, pose, geometry and texture versions,
//    pending texture uploads). Other renders (get_render() captures) always pass.
//
// window.__sdbdView counts the frames drawn and skipped and keeps the last frame's time;
// measure(n) draws n frames, each waited for: the time a frame really takes, in ms.
(function () {
  if (window.__sdbdView) return;
  var AWAKE_MS = 400;
  var MAX_LIGHTS = 4;
  var MARKER = "_spheres_";
  // the sprite is this much wider than the sphere at its centre's depth: an off-axis sphere's
  // outline (an ellipse, elongated by 1 / cos of its angle off the axis) stays inside it up to
  // 35 degrees off the axis
  var SPRITE = "1.25";
  var stats = { drawn: 0, skipped: 0, lastMs: 0, awakeUntil: 0, installed: false, patched: 0 };
  window.__sdbdView = stats;

  function wake() {
    stats.awakeUntil = performance.now() + AWAKE_MS;
  }
  ["pointerdown", "pointermove", "pointerup", "wheel", "keydown", "keyup", "resize"].forEach(function (name) {
    window.addEventListener(name, wake, { capture: true, passive: true });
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
    "  gl_FragColor = vec4(colour, 1.0);",
    "  #include <tonemapping_fragment>",
    "  #include <colorspace_fragment>",
    "  vec4 clip = projectionMatrix * vec4(surface, 1.0);",
    "  gl_FragDepth = 0.5 * (clip.z / clip.w) + 0.5;",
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
        if (object.isPoints) found.push(object);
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
    // viser keeps `scale` = point size / tan(fov / 2) x canvas height for the main camera
    // (updated before each main frame); the radius is taken from it at a main frame and kept
    // for captures, which use other cameras and sizes
    var points = spherePoints(mutable);
    if (!points.length) return;
    var main = camera === mutable.camera && gl.getRenderTarget() === null;
    var unitsPerPixel = Math.tan((camera.fov * Math.PI) / 360) / gl.domElement.height;
    var light = { direction: new Float32Array(3 * MAX_LIGHTS), colour: new Float32Array(3 * MAX_LIGHTS) };
    var count = lights(mutable.scene, camera, light);
    points.forEach(function (object) {
      patch(object);
      var uniforms = object.material.uniforms;
      if (!object.material.__sdbdSpheres) return;
      if (main || !uniforms.sdbdRadius.value) uniforms.sdbdRadius.value = uniforms.scale.value * unitsPerPixel;
      uniforms.sdbdUnitsPerPixel.value = unitsPerPixel;
      uniforms.sdbdLights.value = count;
      uniforms.sdbdLightDirection.value.set(light.direction);
      uniforms.sdbdLightColour.value.set(light.colour);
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
    var last = null;
    gl.render = function (target, camera) {
      prepareSpheres(mutable, camera, gl);
      if (target !== mutable.scene || camera !== mutable.camera || gl.getRenderTarget() !== null) {
        return render(target, camera);
      }
      var key = signature(target, camera, gl);
      if (key === last && performance.now() > stats.awakeUntil) {
        stats.skipped += 1;
        return;
      }
      last = key;
      var t0 = performance.now();
      render(target, camera);
      stats.lastMs = performance.now() - t0;
      stats.drawn += 1;
    };
    stats.measure = function (n) {
      var context = gl.getContext();
      var pixel = new Uint8Array(4);
      var times = [];
      for (var k = 0; k < n; k++) {
        var t0 = performance.now();
        prepareSpheres(mutable, mutable.camera, gl);
        render(mutable.scene, mutable.camera);
        context.readPixels(0, 0, 1, 1, context.RGBA, context.UNSIGNED_BYTE, pixel);  // waits for the frame
        times.push(performance.now() - t0);
      }
      return times;
    };
    stats.installed = true;
    wake();
    request();
  }
  install();
})();
