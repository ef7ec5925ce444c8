// frde dashboard: refresh the parts of a page marked data-refresh="URL" once a second.
// The pages are complete without this script; it only keeps them current.
(function () {
  "use strict";
  var PERIOD_MS = 1000;

  function done(el) {
    // data-until-selector + data-until-text: stop once that element (after a refresh of the
    // page's other parts) shows the text, after one last refresh
    var sel = el.getAttribute("data-until-selector");
    if (!sel) return false;
    var node = document.querySelector(sel);
    return node && node.textContent.trim() === el.getAttribute("data-until-text");
  }

  function refresh(el) {
    var url = el.getAttribute("data-refresh");
    var last = el.innerHTML;
    var stopAfter = false;
    el.setAttribute("data-refresh-state", "live");
    function tick() {
      if (document.hidden) { return setTimeout(tick, PERIOD_MS); }
      stopAfter = stopAfter || done(el);
      fetch(url, { credentials: "same-origin", headers: { "Accept": "text/html" } })
        .then(function (r) {
          if (r.redirected || r.status === 401) { window.location.reload(); throw new Error("auth"); }
          if (!r.ok) throw new Error("HTTP " + r.status);
          return r.text();
        })
        .then(function (html) {
          if (html !== last) {
            el.innerHTML = html;
            last = html;
          }
          var finished = el.hasAttribute("data-reload-when-done") &&
            el.querySelector(".badge.succeeded, .badge.failed, .badge.cancelled");
          if (finished) { window.location.reload(); return; }
          if (stopAfter) { el.setAttribute("data-refresh-state", "stopped"); return; }
          setTimeout(tick, PERIOD_MS);
        })
        .catch(function () { setTimeout(tick, 3 * PERIOD_MS); });
    }
    setTimeout(tick, PERIOD_MS);
  }

  document.addEventListener("DOMContentLoaded", function () {
    var els = document.querySelectorAll("[data-refresh]");
    for (var i = 0; i < els.length; i++) refresh(els[i]);
  });
})();
