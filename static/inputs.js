// sdbd: make sure the value a number field shows is the value the server has.
//
// viser's client sends GUI updates through one throttled sender shared by every control
// (50 ms): a value typed less than 50 ms before another control's message (a click on
// "Start new pile", a Tab into the next field) is replaced by that message and never sent,
// although the field shows it. This script watches the fields' input events, and before any
// GUI message leaves (and 150 ms after the last keystroke) sends the value of every field
// whose shown value differs from the last one sent. It wraps Worker.prototype.postMessage, the
// door through which viser's websocket worker sends messages.
(function () {
  if (window.__sdbdInputs) return;
  window.__sdbdInputs = true;
  var post = Worker.prototype.postMessage;
  var worker = null;
  var sent = {};
  var dirty = {};
  var timer = null;

  function shown(id) {
    var element = document.getElementById(id);
    if (!element) return null;
    var text = String(element.value).replace(/[\s,]/g, "");
    if (text === "" || !/^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$/.test(text)) return null;
    var value = Number(text);
    return isFinite(value) ? value : null;
  }

  function flush(except) {
    if (worker === null) return;
    for (var id in dirty) {
      if (id === except) continue;
      var value = shown(id);
      delete dirty[id];
      if (value === null || sent[id] === value) continue;
      sent[id] = value;
      post.call(worker, {
        type: "send",
        message: { type: "GuiUpdateMessage", uuid: id, updates: { value: value } },
      });
    }
  }

  // Other sdbd scripts send messages through here (queued until viser has sent its first).
  var pending = [];
  window.__sdbdSend = function (message) {
    if (worker === null) pending.push(message);
    else post.call(worker, { type: "send", message: message });
  };

  Worker.prototype.postMessage = function (data) {
    if (data && data.type === "send" && data.message) {
      if (worker === null) {
        worker = this;
        var queued = pending;
        pending = [];
        for (var i = 0; i < queued.length; i++) post.call(worker, { type: "send", message: queued[i] });
      }
      worker = this;
      var message = data.message;
      var own = message.type === "GuiUpdateMessage" ? message.uuid : null;
      flush(own);
      if (own !== null && message.updates && "value" in message.updates) {
        sent[own] = message.updates.value;
      }
    }
    return post.apply(this, arguments);
  };

  document.addEventListener(
    "input",
    function (event) {
      var element = event.target;
      if (!element || element.tagName !== "INPUT" || !element.id) return;
      dirty[element.id] = true;
      clearTimeout(timer);
      timer = setTimeout(function () { flush(null); }, 150);
    },
    true,
  );
})();
