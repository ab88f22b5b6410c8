// musclefinger: the self-contained animation page.
//
// Loaded after meshcat's viewer script. The page calls
//   musclefingerPage.replay(viewer, commands)  with the scene as base64 msgpack commands
//                                               (the animation last), and
//   musclefingerPage.overlay(viewer, settings) with {animated, slowdown, t0, duration,
//                                               playback} to run the text overlay's clock.
// A fragment "#t=2.5" (or a query "?t=2.5") pauses the animation at 2.5 s of playback.
// window.musclefinger holds the settings; its "ready" turns true once the animation runs.
var musclefingerPage = (function () {
  "use strict";

  function replay(viewer, commands) {
    for (var i = 0; i < commands.length; i++) {
      var s = atob(commands[i]);
      var bytes = new Uint8Array(s.length);
      for (var k = 0; k < s.length; k++) { bytes[k] = s.charCodeAt(k); }
      viewer.handle_command_bytearray(bytes);
    }
  }

  function query() {
    var s = location.hash.replace(/^#/, "");
    if (!s) { s = location.search.replace(/^\?/, ""); }
    return new URLSearchParams(s);
  }

  function overlay(viewer, settings) {
    var mf = settings;
    window.musclefinger = mf;
    var clock = document.getElementById("mf-clock");

    function seek() {
      var t = parseFloat(query().get("t"));
      if (!isFinite(t)) { return; }
      var a = viewer.animator;
      a.play(); a.pause(); a.seek(t);
      a.display_progress(Math.max(0, Math.min(a.duration, t)));
      mf.seeked = t;
    }

    function tick() {
      if (clock) {
        clock.textContent = "t = " + (mf.t0 + viewer.animator.time / mf.slowdown).toFixed(4) + " s";
      }
      requestAnimationFrame(tick);
    }

    function start() {
      if (!mf.animated) { return; }
      if (!(viewer && viewer.animator && viewer.animator.actions.length > 0)) {
        setTimeout(start, 20); return;
      }
      seek();
      window.addEventListener("hashchange", seek);
      mf.ready = true;
      tick();
    }

    start();
  }

  return { replay: replay, overlay: overlay };
})();
