var pdPending = true;  // a #t=... still to apply once the animation is there
var pdHold = null;     // the frozen playback time, re-applied after every later scene message
function pdSeek() {
  var m = /(?:^#|[#&?])t=([-+0-9.eE]+)/.exec(window.location.hash);
  if (!m) { pdPending = false; return; }
  if (PD === null || viewer.animator.actions.length === 0) return;
  var time = Math.max(0, (parseFloat(m[1]) - PD.t0) / PD.speed);
  viewer.animator.pause();
  viewer.animator.seek(0);
  viewer.animator.seek(time);
  viewer.animator.display_progress(time);
  pdPending = false;
  pdHold = time;
}
// three.js writes an animated value only when it changed since its last write, so a
// scene message that arrives after the seek (live page) would stay: seeking to the start
// (where the scene's own transforms come from) and back rewrites every moving part.
(function () {
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    handle(cmd);
    if (pdHold !== null && !viewer.animator.playing && cmd.type !== "set_animation") {
      viewer.animator.seek(0);
      viewer.animator.seek(pdHold);
    }
  };
})();
function pdTick() {
  if (pdPending) pdSeek();
  if (viewer.animator.playing) pdHold = null;
  var el = document.getElementById("pd-time");
  if (el && PD !== null && viewer.animator.actions.length > 0)
    el.textContent = "t = " + (PD.t0 + viewer.animator.time * PD.speed).toFixed(3) + " s";
  requestAnimationFrame(pdTick);
}
window.addEventListener("hashchange", function () { pdPending = true; pdSeek(); });
pdTick();
