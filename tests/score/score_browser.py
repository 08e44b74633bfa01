"""Headless Chromium checks of the HTML reports (helper for the score tests)."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--mute-audio",
]

PROBE = """<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  var t = e.target && e.target !== window ? (e.target.tagName || '') + ' failed to load' : (e.message || 'error');
  window.__errors.push(String(t));
}, true);
(function () {
  var orig = console.error;
  console.error = function () { window.__errors.push('console.error: ' + Array.prototype.join.call(arguments, ' ')); orig.apply(console, arguments); };
})();
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var v = document.getElementById('verdict');
  var vid = document.querySelector('video');
  var out = {
    images: imgs.length,
    broken: imgs.filter(function (i) { return !(i.complete && i.naturalWidth > 0); }).map(function (i) { return i.alt; }),
    verdict: v ? {success: v.dataset.success, twin: v.dataset.twinSuccess, critic: v.dataset.criticVerdict} : null,
    video: vid ? {error: vid.error ? vid.error.code : null, canPlay: vid.canPlayType('video/mp4; codecs="avc1.42E01E"')} : null,
    errors: window.__errors
  };
  var pre = document.createElement('pre');
  pre.id = 'probe-result';
  pre.textContent = JSON.stringify(out);
  document.body.appendChild(pre);
});
</script>"""


def chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return "/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None


def probe_report(html_path, timeout: float = 90.0) -> dict:
    """Open a copy of the page with a probe script; return its findings plus console errors."""
    exe = chromium()
    if exe is None:
        raise FileNotFoundError("chromium")
    text = Path(html_path).read_text()
    text = text.replace("<head>", "<head>" + PROBE, 1)
    with tempfile.TemporaryDirectory(prefix="pwtf-chromium-") as tmp:
        page = Path(tmp) / "page.html"
        page.write_text(text)
        cmd = [
            exe,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp}/profile",
            "--enable-logging=stderr",
            "--v=0",
            "--virtual-time-budget=5000",
            "--dump-dom",
            page.as_uri(),
        ]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    m = re.search(r'<pre id="probe-result">(.*?)</pre>', proc.stdout, re.S)
    if m is None:
        raise RuntimeError(f"probe result not found; chromium rc={proc.returncode}\n{proc.stderr[-2000:]}")
    import html as _html

    out = json.loads(_html.unescape(m.group(1)))
    console = [
        ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln and ("rror" in ln or "Uncaught" in ln)
    ]
    out["console_errors"] = console
    return out
