/* jointscope dashboard: optional, our own, no dependency. Every page works without it.
   - Live updates: on a page with <meta name="jst-live" content="SECONDS">, ask /live.json
     every SECONDS whether a test, an assessment or a maintenance event landed; if so,
     fetch the page again and swap its <main> in place (no reload). While a form field has
     focus or holds typed text, nothing is swapped: a notice offers the refresh instead.
   - The test page's report frame takes the height of its content. */
(function () {
  "use strict";
  var status = document.getElementById("live");

  function say(text) { if (status) { status.textContent = text; } }

  function editing() {
    var main = document.getElementById("main");
    if (!main) { return false; }
    var el = document.activeElement;
    if (el && main.contains(el) && /^(INPUT|TEXTAREA|SELECT)$/.test(el.tagName)) { return true; }
    // A field changed from what the page was sent with: typed text, a ticked box, a choice.
    var fields = main.querySelectorAll("input, textarea, select");
    for (var i = 0; i < fields.length; i++) {
      var f = fields[i];
      if (f.type === "checkbox" || f.type === "radio") {
        if (f.checked !== f.defaultChecked) { return true; }
      } else if (f.tagName === "SELECT") {
        for (var k = 0; k < f.options.length; k++) {
          if (f.options[k].selected !== f.options[k].defaultSelected) { return true; }
        }
      } else if (f.type !== "hidden" && f.value !== f.defaultValue) {
        return true;
      }
    }
    return false;
  }

  function swap() {
    return fetch(location.href, { credentials: "same-origin", headers: { Accept: "text/html" } })
      .then(function (r) { return r.ok ? r.text() : null; })
      .then(function (html) {
        if (!html) { return; }
        var doc = new DOMParser().parseFromString(html, "text/html");
        var fresh = doc.getElementById("main"), old = document.getElementById("main");
        if (!fresh || !old) { return; }
        old.replaceWith(document.importNode(fresh, true));
        say("Updated " + new Date().toLocaleTimeString() + ": new results.");
      });
  }

  var meta = document.querySelector('meta[name="jst-live"]');
  if (meta && window.fetch && window.DOMParser) {
    var every = Math.max(2, parseFloat(meta.content) || 5) * 1000, stamp = null, pending = false;
    var poll = function () {
      if (document.hidden) { return; }
      fetch("/live.json", { credentials: "same-origin", cache: "no-store" })
        .then(function (r) { return r.ok ? r.json() : null; })
        .then(function (j) {
          if (!j || !j.stamp) { return; }
          if (stamp === null) { stamp = j.stamp; return; }
          if (j.stamp === stamp && !pending) { return; }
          stamp = j.stamp;
          if (editing()) {
            pending = true;
            say("New results are in: reload the page to see them (your typing is kept until then).");
            return;
          }
          pending = false;
          return swap();
        })
        .catch(function () { /* the server is restarting: try again next time */ });
    };
    poll();
    setInterval(poll, every);
  }

  function fit(frame) {
    try {
      var doc = frame.contentDocument;
      if (doc && doc.body) { frame.style.height = (doc.documentElement.scrollHeight + 8) + "px"; }
    } catch (e) { /* not ours: keep the fixed height */ }
  }
  var frames = document.querySelectorAll("iframe.report");
  for (var i = 0; i < frames.length; i++) {
    (function (frame) {
      frame.addEventListener("load", function () { fit(frame); });
      fit(frame);
    })(frames[i]);
  }
}());
