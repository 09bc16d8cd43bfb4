"""3b. One tab's page script (renderer and frame-rate probe, link parameters, shortcut keys) and its render quality:
light (no shadows, no environment map, half the pixels) or full.

Under software WebGL (SwiftShader, llvmpipe: a laptop whose browser has no GPU driver, or headless Chromium) the
full render's shadow maps and environment map cost seconds per change and leave a couple of frames per second.
Every tab therefore starts in the light render, and a small script run in the page (``PROBE_JS``) reports the
WebGL renderer string and the page's frame rate. The session keeps the light render (and says so) when the
renderer is a software one or the page draws fewer than ``MIN_FPS`` frames per second, and turns the full render
on otherwise; the frame rate is probed again after that, and a slow full render goes back to light.

The same script reports the page's link parameters (``?design=...&terrain=...&height=...``) and the keyboard
shortcuts (space, r, z, y). It reports by typing a JSON line into the tab's read-only "Browser" text field (the
field's label is found through its ``for`` attribute, the widget's id), so each report reaches the server as an
ordinary GUI event of that tab. viser runs the script with ``new Function``; nothing else is loaded.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass

MIN_FPS = 20.0
SOFTWARE_RENDERERS = re.compile(r"swiftshader|llvmpipe|softpipe|software|basic render|mesa offscreen", re.I)
PROBE_SECONDS = 2.0
SHORTCUTS = {"space": "play / pause", "r": "reset the run", "z": "undo the last design edit",
             "y": "redo"}


def configure(scene, lite: bool) -> None:
    """Set the scene's lights for the light or the full render (idempotent; safe to switch back and forth)."""
    if lite:
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        scene.configure_environment_map(None)
        # Without the environment map, faces turned away from the sun would be black: add a soft fill.
        scene.add_light_hemisphere("/fill_light", sky_color=(255, 255, 255), ground_color=(120, 110, 100),
                                   intensity=1.2)
    else:
        scene.remove_by_name("/fill_light")
        scene.configure_default_lights(enabled=True, cast_shadow=True)
        scene.configure_environment_map("warehouse")


@dataclass(frozen=True)
class PageReport:
    """One line from the page script: a renderer / frame-rate report, or a shortcut key."""

    renderer: str = ""
    fps: float | None = None  # None: not measured (the first report is sent at once)
    phase: str = ""  # "initial" (with the link's query), "fps", or "recheck" (after a switch to the full render)
    query: str = ""  # the page's ?design=...&terrain=...&height=... (initial report)
    key: str = ""  # a shortcut key (space, r, z, y)
    port: int = 0  # a port clicked in the design diagram (1..6)

    @property
    def software(self) -> bool:
        return bool(SOFTWARE_RENDERERS.search(self.renderer))

    @property
    def slow(self) -> bool:
        return self.fps is not None and self.fps < MIN_FPS

    def reason(self) -> str:
        if self.software:
            return f"this browser draws with software WebGL ({self.renderer})"
        if self.slow:
            return f"this browser draws {self.fps:.0f} frames per second (fewer than {MIN_FPS:g})"
        return ""


def parse_report(text: str) -> PageReport | None:
    """The page script's JSON line; None for anything else (an empty field, a user's typing)."""
    try:
        data = json.loads(text)
        fps = data.get("fps")
        return PageReport(renderer=str(data.get("renderer", ""))[:200], fps=None if fps is None else float(fps),
                          phase=str(data.get("phase", ""))[:20], query=str(data.get("query", ""))[:500],
                          key=str(data.get("key", ""))[:10], port=_port(data.get("port", 0)))
    except (TypeError, ValueError, AttributeError):
        return None


def _port(value) -> int:
    port = int(value or 0)
    if not 0 <= port <= 6:
        raise ValueError(f"port {port}: allowed 1..6")
    return port


LINK_FIELDS = ("design", "terrain", "height", "seed")


def link_parameters(query: str) -> dict[str, str]:
    """``?design=lwllwl&terrain=curbs&height=6`` → {"design": "lwllwl", ...}; other keys are refused (ValueError)
    so that a mistyped link says what is wrong instead of being ignored."""
    from urllib.parse import parse_qsl

    pairs = parse_qsl(query.lstrip("?"), keep_blank_values=True)
    out: dict[str, str] = {}
    for key, value in pairs:
        if key not in LINK_FIELDS:
            raise ValueError(f"link parameter {key!r}: unknown; allowed: {', '.join(LINK_FIELDS)}")
        out[key] = value
    return out


def page_script(field_id: str, measure_fps: bool, shortcuts: bool, phase: str = "initial") -> str:
    """JavaScript for one tab's page. It reports (as JSON lines typed into the field whose label is
    ``label[for=field_id]``) the link's query string and the WebGL renderer at once, the frame rate after
    ``PROBE_SECONDS`` (with ``measure_fps``), and, with ``shortcuts``, each shortcut key pressed outside a text
    box: space, r, z, y (see ``SHORTCUTS``). A later call with ``shortcuts=False`` only measures again."""
    source = """
(() => {
  const fieldId = __ID__, phase = __PHASE__, measure = __MEASURE__, seconds = __SECONDS__;
  const keys = __KEYS__;
  let renderer = "unknown", sent = 0;
  try {
    const gl = document.createElement("canvas").getContext("webgl2") ||
               document.createElement("canvas").getContext("webgl");
    if (!gl) renderer = "no WebGL";
    else {
      const ext = gl.getExtension("WEBGL_debug_renderer_info");
      renderer = String(ext ? gl.getParameter(ext.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER));
      const lose = gl.getExtension("WEBGL_lose_context");
      if (lose) lose.loseContext();
    }
  } catch (e) { renderer = "WebGL error: " + e; }
  function send(report, tries) {
    const label = document.querySelector('label[for="' + fieldId + '"]');
    let input = null;
    for (let el = label; el && !input; el = el.parentElement) input = el.querySelector("input");
    if (!input) {
      if (tries > 0) setTimeout(() => send(report, tries - 1), 100);
      return;
    }
    report.n = ++sent;  // every report differs from the previous one, so the field always changes
    report.at = Date.now();
    const setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, "value").set;
    setter.call(input, JSON.stringify(report));
    input.dispatchEvent(new Event("input", { bubbles: true }));
  }
  if (phase === "initial") send({ renderer: renderer, fps: null, phase: phase, query: location.search }, 200);
  if (keys.length && !window.__modbotKeys) {
    window.__modbotKeys = true;
    window.addEventListener("keydown", (e) => {
      const t = e.target, tag = t && t.tagName ? t.tagName.toLowerCase() : "";
      if (tag === "input" || tag === "textarea" || tag === "select" || (t && t.isContentEditable)) return;
      if (e.ctrlKey || e.metaKey || e.altKey) return;
      const key = e.key === " " ? "space" : e.key.toLowerCase();
      if (!keys.includes(key)) return;
      e.preventDefault();
      send({ key: key }, 0);
    });
  }
  if (keys.length && !window.__modbotPorts) {
    window.__modbotPorts = true;  // ports of the design diagram (app.gui.graph_svg) are clickable
    document.addEventListener("click", (e) => {
      const el = e.target && e.target.closest ? e.target.closest("[data-modbot-port]") : null;
      if (el) send({ port: Number(el.getAttribute("data-modbot-port")) }, 0);
    });
  }
  if (!measure) return;
  let frames = 0, t0 = 0;
  function tick(now) {
    if (!t0) t0 = now;
    frames++;
    if (now - t0 < seconds * 1000) requestAnimationFrame(tick);
    else send({ renderer: renderer, fps: 1000 * (frames - 1) / (now - t0),
                phase: phase === "initial" ? "fps" : phase }, 50);
  }
  // Start counting a second after the script runs: the page's first frames are busy building the scene.
  setTimeout(() => requestAnimationFrame(tick), 1000);
})();
"""
    values = {"__ID__": json.dumps(field_id), "__PHASE__": json.dumps(phase),
              "__MEASURE__": "true" if measure_fps else "false", "__SECONDS__": json.dumps(PROBE_SECONDS),
              "__KEYS__": json.dumps(list(SHORTCUTS) if shortcuts else [])}
    for token, value in values.items():
        source = source.replace(token, value)
    return source


LITE_PIXEL_RATIO = 0.5


def pixel_ratio_script(ratio: float | None) -> str:
    """JavaScript that draws the 3D view at ``ratio`` canvas pixels per CSS pixel (None: viser's own adaptive
    ratio). Under software WebGL a frame's cost grows with its pixels: at half the ratio the bench's frame rate
    while a run plays went from 5.5-9 to 15-30 frames per second (docs/studio.md). viser reads its fixed ratio from
    the page's ``?fixedDpr=`` or from its settings store, which it exposes as ``window.__viserTestpoints``; the
    script waits for the viewer to mount, and leaves a ratio the user put in the address alone."""
    source = """
(() => {
  if (new URLSearchParams(location.search).has("fixedDpr")) return;
  let tries = 100;
  (function apply() {
    const points = window.__viserTestpoints;
    if (points && points.devSettings) points.devSettings.set({ fixedDpr: __RATIO__ });
    else if (tries-- > 0) setTimeout(apply, 100);
  })();
})();
"""
    return source.replace("__RATIO__", "null" if ratio is None else json.dumps(float(ratio)))


def run_script(client, source: str) -> bool:
    """Run ``source`` in one tab's page; False where this viser version has no way to (then no probe runs)."""
    try:
        from viser import _messages

        client.scene._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))
        return True
    except (ImportError, AttributeError):
        return False
