// sdbd: open a folder of the control panel and scroll to it (a replay just started: its slider
// and buttons must be in sight). viser's folders open only at their creation or on a click of
// their header; __sdbdReveal(label) clicks the header of the folder of that label when the
// folder is closed, then scrolls it to the top of the panel.
(function () {
  if (window.__sdbdReveal) return;

  function header(label) {
    var found = null;
    document.querySelectorAll(".mantine-Paper-root").forEach(function (element) {
      if (found) return;
      var own = Array.prototype.filter.call(element.childNodes, function (node) {
        return node.nodeType === Node.TEXT_NODE;
      }).map(function (node) { return node.textContent; }).join("").trim();
      if (own === label && element.nextElementSibling) found = element;
    });
    return found;
  }

  function closed(head) {
    var body = head.nextElementSibling;
    return !body || body.offsetHeight === 0 || getComputedStyle(body).display === "none";
  }

  window.__sdbdReveal = function (label, tries) {
    var head = header(label);
    if (!head) {
      if ((tries || 0) < 50) setTimeout(function () { window.__sdbdReveal(label, (tries || 0) + 1); }, 100);
      return false;
    }
    if (closed(head)) head.click();
    // scroll the panel so that the folder's header is at its top, again while the folder opens
    [50, 300, 700, 1200, 2000, 3000].forEach(function (delay) {
      setTimeout(function () { scrollToTop(head); }, delay);
    });
    return true;
  };

  function scrollToTop(element) {
    for (var box = element.parentElement; box; box = box.parentElement) {
      var style = getComputedStyle(box);
      if (/(auto|scroll)/.test(style.overflowY) && box.scrollHeight > box.clientHeight) {
        box.scrollTop += element.getBoundingClientRect().top - box.getBoundingClientRect().top;
        return;
      }
    }
    element.scrollIntoView({ block: "start" });
  }
})();
