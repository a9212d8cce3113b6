#!/usr/bin/env python3
"""Opens an odegrud HTML report in headless Chromium and checks that it loads without
console errors and that every picture is drawn: the screenshot is not blank inside the
box of each <figure class="picture">. Standard library only (the PNG is decoded here).

Usage: check_report_browser.py CHROMIUM REPORT.html WORKDIR
Run through scripts/check_report_browser.sh, which finds Chromium and makes a report.
"""
import json
import re
import struct
import subprocess
import sys
import zlib
from pathlib import Path

# Opens every <details>, then records each picture's box, the page size and any error.
PROBE = """<script>
window.__odegrudErrors = [];
window.addEventListener('error', function (e) {
  window.__odegrudErrors.push(String(e.message || (e.target && (e.target.src || e.target.href)) || e));
}, true);
window.addEventListener('load', function () {
  document.querySelectorAll('details').forEach(function (d) { d.open = true; });
  var figs = Array.prototype.map.call(document.querySelectorAll('figure.picture'), function (f) {
    var s = f.querySelector('svg');
    var r = s ? s.getBoundingClientRect() : {left: 0, top: 0, width: 0, height: 0};
    return {name: f.getAttribute('data-picture'), x: r.left + window.scrollX, y: r.top + window.scrollY, w: r.width, h: r.height};
  });
  var out = document.createElement('pre');
  out.id = 'odegrud-probe';
  out.textContent = JSON.stringify({figs: figs, height: document.documentElement.scrollHeight, errors: window.__odegrudErrors});
  document.body.appendChild(out);
});
</script>
"""
WIDTH = 1400
SCALE = 0.5  # asked-for screenshot pixels per CSS pixel (Chromium's minimum): a PNG Python decodes quickly
NON_WHITE = 235  # a pixel with any channel below this is ink
MIN_INK = 0.01  # fraction of a picture's box that must be ink


def chromium(browser, *args):
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           "--enable-logging=stderr", "--v=0", "--virtual-time-budget=10000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def decode_png(path):
    """(width, height, rows of RGB(A) bytes) of an 8-bit RGB or RGBA PNG."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    pos, idat, width, height, channels = 8, b"", 0, 0, 0
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour in (2, 6), f"unsupported PNG: depth {depth}, colour type {colour}"
            channels = 3 if colour == 2 else 4
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw, stride, rows, prev = zlib.decompress(idat), width * channels, [], bytearray(width * channels)
    for y in range(height):
        f, line = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):
            a = line[i - channels] if i >= channels else 0
            b, c = prev[i], prev[i - channels] if i >= channels else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        rows.append(line)
        prev = line
    return width, height, channels, rows


def ink_fraction(png, box):
    width, height, channels, rows = png
    scale = width / WIDTH  # the scale Chromium used, whatever was asked for
    x0, y0 = max(0, int(box["x"] * scale)), max(0, int(box["y"] * scale))
    x1, y1 = min(width, int((box["x"] + box["w"]) * scale)), min(height, int((box["y"] + box["h"]) * scale))
    if x1 <= x0 or y1 <= y0:
        return 0.0
    ink = 0
    for y in range(y0, y1):
        row = rows[y]
        for x in range(x0, x1):
            p = row[x * channels:x * channels + 3]
            ink += min(p) < NON_WHITE
    return ink / ((x1 - x0) * (y1 - y0))


def main():
    browser, report, work = sys.argv[1], Path(sys.argv[2]), Path(sys.argv[3])
    html = report.read_text(encoding="utf-8")
    probed = work / "probed.html"
    probed.write_text(html.replace("<head>", "<head>\n" + PROBE, 1), encoding="utf-8")
    url = probed.resolve().as_uri()

    dom = chromium(browser, f"--window-size={WIDTH},1000", "--dump-dom", url)
    match = re.search(r'<pre id="odegrud-probe">(.*?)</pre>', dom.stdout, re.S)
    if not match:
        sys.exit(f"FAIL: the page did not finish loading in Chromium:\n{dom.stderr[-2000:]}")
    probe = json.loads(match.group(1).replace("&quot;", '"').replace("&lt;", "<").replace("&gt;", ">").replace("&amp;", "&"))
    console = [l for l in dom.stderr.splitlines() if ":CONSOLE(" in l or "Uncaught" in l]
    failures = [f"console: {l}" for l in console] + [f"page error: {e}" for e in probe["errors"]]

    height = int(probe["height"]) + 20
    shot = work / "report.png"
    result = chromium(browser, f"--window-size={WIDTH},{height}", f"--force-device-scale-factor={SCALE}",
                      f"--screenshot={shot}", url)
    if not shot.exists():
        sys.exit(f"FAIL: no screenshot:\n{result.stderr[-2000:]}")
    png = decode_png(shot)
    figs = probe["figs"]
    if not figs:
        failures.append("the report has no pictures")
    least = 1.0
    for fig in figs:
        if fig["w"] < 50 or fig["h"] < 50:
            failures.append(f"picture {fig['name']} is laid out {fig['w']:.0f} x {fig['h']:.0f} px")
            continue
        ink = ink_fraction(png, fig)
        least = min(least, ink)
        if ink < MIN_INK:
            failures.append(f"picture {fig['name']} looks blank ({100 * ink:.2f}% ink)")
    if failures:
        print("FAIL: " + "\n      ".join(failures))
        sys.exit(1)
    print(f"ok: {report} loads in Chromium without console errors; all {len(figs)} pictures drawn "
          f"(least ink {100 * least:.1f}% of a picture's box; page {WIDTH} x {height} px)")


if __name__ == "__main__":
    main()
