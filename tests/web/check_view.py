#!/usr/bin/env python3
"""Checks of the report page's 3-D crowd view (tests/cli_report_3d.sh); stdlib only.

  check_view.py embed ASSETS_DIR CROWD_DIR
      crowd_scene.js holds scene.gltf, crowd.json and every file the glTF's buffers and
      images name (relative URIs, percent-decoded), byte for byte; data: URIs stay.
  check_view.py status DOM.html CHROME_STDERR [KEY=VALUE ...]
      the page's status (<pre id="gpdm3d-status">, written by crowd_view.js) says ready
      with no errors, Chromium's log has no uncaught error, and each KEY (a dotted path
      into the status) has VALUE; prints the status's JSON on stdout.
  check_view.py panel DOM.html CROWD_JSON AGENT
      the side panel shows AGENT and its figures from crowd.json (seed, chain, chain
      diagnostics, quality) as the page's data-key / data-value rows.
  check_view.py shot A.png B.png X Y W H
      in the rectangle (the canvas, CSS pixels = screenshot pixels), picture A is not
      blank and B differs from A.
Exit 0 when the check holds, 1 with one line saying what is wrong.
"""
import base64
import html.parser
import json
import math
import os
import re
import struct
import sys
import urllib.parse
import zlib


def fail(msg):
    print("check_view: " + msg)
    sys.exit(1)


# ---- crowd_scene.js --------------------------------------------------------------------
def scene_script(path):
    """window.GPDM_CROWD_SCENE = {...}; as a dict (the object literal is JSON once its
    line continuations, backslash + line feed, are taken out)"""
    text = open(path, encoding="utf-8").read()
    m = re.search(r"window\.GPDM_CROWD_SCENE = (\{.*\});\s*$", text, re.S)
    if not m:
        fail(path + ": no window.GPDM_CROWD_SCENE = {...};")
    return json.loads(m.group(1).replace("\\\n", ""))


def check_embed(assets, crowd_dir):
    s = scene_script(os.path.join(assets, "crowd_scene.js"))
    gltf_path = os.path.join(crowd_dir, "scene.gltf")
    if s["gltf"] != open(gltf_path, encoding="utf-8").read():
        fail("the embedded glTF differs from " + gltf_path)
    if s["crowd"] != open(os.path.join(crowd_dir, "crowd.json"), encoding="utf-8").read():
        fail("the embedded crowd.json differs from the file")
    g = json.loads(s["gltf"])
    uris = [b["uri"] for k in ("buffers", "images") for b in g.get(k, []) if "uri" in b]
    if not uris:
        fail("the glTF names no buffer file")
    for u in uris:
        if u.startswith("data:"):
            continue
        if u not in s["files"]:
            fail("crowd_scene.js lacks " + u)
        want = open(os.path.join(crowd_dir, urllib.parse.unquote(u)), "rb").read()
        if base64.b64decode(s["files"][u]) != want:
            fail("the embedded %s differs from the file" % u)
    for f in ("three/three.min.js", "three/OrbitControls.js", "three/GLTFLoader.js",
              "crowd_view.js", "crowd_view.css"):
        if os.path.getsize(os.path.join(assets, f)) < 500:
            fail(f + " is missing or short")


# ---- the dumped DOM --------------------------------------------------------------------
class Dom(html.parser.HTMLParser):
    """the status <pre>'s text and the side panel's rows"""

    def __init__(self):
        super().__init__()
        self.status, self.in_status, self.panel_agent, self.rows = "", False, None, {}
        self.depth, self.panel_depth = 0, None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.depth += 1
        if a.get("id") == "gpdm3d-status":
            self.in_status = True
        if a.get("id") == "gpdm3d-panel":
            self.panel_agent, self.panel_depth = a.get("data-agent"), self.depth
        if self.panel_depth is not None and tag == "tr" and "data-key" in a:
            self.rows[a["data-key"]] = a.get("data-value")

    def handle_endtag(self, tag):
        if self.panel_depth == self.depth:
            self.panel_depth = None
        self.depth -= 1
        if tag == "pre":
            self.in_status = False

    def handle_data(self, d):
        if self.in_status:
            self.status += d


def dom(path):
    p = Dom()
    p.feed(open(path, encoding="utf-8").read())
    if not p.status:
        fail(path + ": no #gpdm3d-status (the view's script did not run)")
    return p, json.loads(p.status)


def check_status(dom_path, stderr_path, pairs):
    _, st = dom(dom_path)
    log = open(stderr_path, encoding="utf-8", errors="replace").read()
    uncaught = [l for l in log.splitlines() if "CONSOLE" in l and "Uncaught" in l]
    if uncaught:
        fail("console: " + uncaught[0])
    if st.get("errors"):
        fail("page errors: " + "; ".join(st["errors"]))
    if st.get("state") != "ready":
        fail("state %r, not ready" % st.get("state"))
    for kv in pairs:
        k, v = kv.split("=", 1)
        got = st
        for part in k.split("."):
            got = got.get(part) if isinstance(got, dict) else None
        ok = str(got) == v or (v.startswith(">") and isinstance(got, (int, float)) and got > float(v[1:]))
        if not ok:
            fail("status %s = %r, want %s" % (k, got, v))
    print(json.dumps(st))


def close(a, b):
    return math.isclose(float(a), float(b), rel_tol=1e-12, abs_tol=1e-12)


def check_panel(dom_path, crowd_path, agent):
    p, _ = dom(dom_path)
    if p.panel_agent != agent:
        fail("the panel shows %r, not %s" % (p.panel_agent, agent))
    info = [a for a in json.load(open(crowd_path))["agents"] if a["node"] == agent]
    if not info:
        fail(agent + " is not in " + crowd_path)
    info = info[0]
    want = {"seed": info["seed"], "chain": info["chain"]}
    for group in ("chain_diagnostics", "quality"):
        for k, v in info.get(group, {}).items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                want[group + "." + k] = v
    if len(want) < 6:
        fail("crowd.json's %s has too few figures: %s" % (agent, sorted(want)))
    for k, v in want.items():
        got = p.rows.get(k)
        if got is None:
            fail("the panel has no row %s" % k)
        same = got == str(v) if isinstance(v, str) else close(got, v)
        if not same:
            fail("panel %s = %s, crowd.json has %r" % (k, got, v))


# ---- screenshots (PNG, 8 bits per sample, not interlaced) ------------------------------
def png_rows(path):
    """(width, height, channels, list of rows as bytes)"""
    b = open(path, "rb").read()
    if b[:8] != b"\x89PNG\r\n\x1a\n":
        fail(path + ": not a PNG")
    i, idat, hdr = 8, [], None
    while i < len(b):
        n, kind = struct.unpack(">I4s", b[i:i + 8])
        body = b[i + 8:i + 8 + n]
        if kind == b"IHDR":
            hdr = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        i += 12 + n
    w, h, depth, ctype, _, _, lace = hdr
    ch = {0: 1, 2: 3, 4: 2, 6: 4}.get(ctype)
    if depth != 8 or lace or not ch:
        fail(path + ": PNG kind not handled (depth %d, colour type %d)" % (depth, ctype))
    raw, stride, rows = zlib.decompress(b"".join(idat)), w * ch, []
    prev = bytearray(stride)
    for y in range(h):
        f, cur = raw[y * (stride + 1)], bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        if f == 1:
            for x in range(ch, stride):
                cur[x] = (cur[x] + cur[x - ch]) & 255
        elif f == 2:
            cur = bytearray((a + b_) & 255 for a, b_ in zip(cur, prev))
        elif f == 3:
            for x in range(stride):
                left = cur[x - ch] if x >= ch else 0
                cur[x] = (cur[x] + ((left + prev[x]) >> 1)) & 255
        elif f == 4:
            for x in range(stride):
                a = cur[x - ch] if x >= ch else 0
                c = prev[x - ch] if x >= ch else 0
                bb = prev[x]
                pa, pb, pc = abs(bb - c), abs(a - c), abs(a + bb - 2 * c)
                cur[x] = (cur[x] + (a if pa <= pb and pa <= pc else bb if pb <= pc else c)) & 255
        rows.append(bytes(cur))
        prev = cur
    return w, h, ch, rows


def crop(path, x, y, w, h):
    """the rectangle's pixels as (r, g, b) tuples (its edges 4 pixels in, off the border)"""
    W, H, ch, rows = png_rows(path)
    x0, y0, x1, y1 = max(0, x + 4), max(0, y + 4), min(W, x + w - 4), min(H, y + h - 4)
    if x1 - x0 < 50 or y1 - y0 < 50:
        fail("%s: the canvas rectangle %s is not inside the %dx%d picture" % (path, (x, y, w, h), W, H))
    px = []
    for r in rows[y0:y1]:
        for i in range(x0 * ch, x1 * ch, ch):
            px.append(tuple(r[i:i + 3]) if ch >= 3 else (r[i],) * 3)
    return px


def check_shots(a, b, x, y, w, h):
    pa, pb = crop(a, x, y, w, h), crop(b, x, y, w, h)
    grey = [sum(p) / 3 for p in pa]
    mean = sum(grey) / len(grey)
    sd = math.sqrt(sum((g - mean) ** 2 for g in grey) / len(grey))
    colours = len(set(pa))
    if sd < 8 or colours < 200:
        fail("%s: the canvas looks blank (grey level sd %.2f, %d colours)" % (a, sd, colours))
    diff = sum(1 for p, q in zip(pa, pb) if max(abs(p[0] - q[0]), abs(p[1] - q[1]), abs(p[2] - q[2])) > 24)
    if diff < 0.002 * len(pa):
        fail("%s and %s: the canvas does not change with the time (%d pixels differ)" % (a, b, diff))
    print("canvas sd %.1f, %d colours; %d of %d pixels differ between the two times" % (sd, colours, diff, len(pa)))


def main(argv):
    if len(argv) >= 3 and argv[0] == "embed":
        check_embed(argv[1], argv[2])
    elif len(argv) >= 3 and argv[0] == "status":
        check_status(argv[1], argv[2], argv[3:])
    elif len(argv) == 4 and argv[0] == "panel":
        check_panel(argv[1], argv[2], argv[3])
    elif len(argv) == 7 and argv[0] == "shot":
        check_shots(argv[1], argv[2], *[int(round(float(v))) for v in argv[3:]])
    else:
        fail("usage: see the file's first comment")


if __name__ == "__main__":
    main(sys.argv[1:])
