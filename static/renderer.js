// sdbd: tell the server which WebGL renderer this browser draws with, so that it can draw fewer
// spheres as meshes for a browser without a GPU (SwiftShader, llvmpipe). The server puts the
// uuid of a hidden text field in place of __UUID__; the value goes out through inputs.js, two
// seconds after the page opened (viser drops the updates of a client it has not registered yet).
(function () {
  var canvas = document.createElement("canvas");
  var gl = canvas.getContext("webgl2") || canvas.getContext("webgl");
  var renderer = "no WebGL";
  if (gl) {
    var info = gl.getExtension("WEBGL_debug_renderer_info");
    renderer = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
  }
  function send() {
    if (!window.__sdbdSend) return setTimeout(send, 200);
    window.__sdbdSend({ type: "GuiUpdateMessage", uuid: "__UUID__", updates: { value: renderer } });
  }
  setTimeout(send, 2000);
})();
