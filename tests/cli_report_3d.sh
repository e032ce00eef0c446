#!/usr/bin/env bash
# Command-line tests of the report page's interactive 3-D crowd view (src/web/crowd_view.js,
# src/host/viz/viz_report3d.c), on a crowd of 4 agents made here (07_01, subsample 4):
# - the crowd's index.html has the 3-D section, its scripts resolve beside the page
#   (index_assets/: three.js r111 copies, the viewer, the scene), nothing remote;
#   crowd_scene.js holds scene.gltf, crowd.json and scene.bin byte for byte;
# - `gpdm report RUN -o RUN/page.html` finds the crowd one folder down, writes page_assets/
#   and does not list it among the run's files;
# - without three.js (GPDM_THREEJS_DIR naming an empty folder) the section is one line
#   naming libjs-three, no assets are written, the rest of the page is as before, exit 0;
#   a broken scene.gltf or one whose buffer lies outside its folder gives a one-line note;
#   a scene with awkward node names ('"', '<', "</script>", U+2028, ...) and a
#   percent-encoded buffer URI embeds byte for byte and loads in the browser;
# - in headless Chromium (WebGL on SwiftShader, no GPU): the page loads with no error
#   (the view's own status, and no uncaught error in Chromium's console log); the canvas
#   is not blank; two times (#t=0&pause, #t=1&pause) give different pictures; #pick=agent_003
#   clicks the agent's projected bones through the page's click handler and ray cast, and
#   the side panel then shows agent_003's seed, chain and figures from crowd.json; played,
#   the view keeps drawing. Exit 77 (skipped) only when no Chromium is installed (after
#   the checks that need none).
. "$(dirname "$0")/cli_lib.sh"
CHECK="$SRC/tests/web/check_view.py"
need_data cmu/07.asf
need_cmd python3
tmpdir report3d

THREE=${GPDM_THREEJS_DIR:-/usr/share/javascript/three}
[ -s "$THREE/three.min.js" ] || [ -s "$THREE/build/three.min.js" ] ||
  { echo "FAIL: no three.js in $THREE (Debian package libjs-three, scripts/install-deps)"; exit 1; }

"$GPDM" learn -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 60 -o "$T/m.gpdm" -q ||
  { echo "FAIL: learn"; exit 1; }
RUN="$T/run"
C="$RUN/crowd"
"$GPDM" crowd "$T/m.gpdm" -n 4 --warmup 10 --iters 5 --no-videos --seed 3 --max-drift 1 -o "$C" -q \
  >"$T/o" 2>"$T/e" && ok || { bad "crowd"; cat "$T/e"; exit 1; }

# --- the page and its assets (no browser) ---
grep -q 'id="gpdm3d"' "$C/index.html" && grep -q '<h2>3-D view</h2>' "$C/index.html" && ok ||
  bad "the crowd's page has no 3-D section"
python3 - "$C/index.html" <<'PY' && ok || bad "the page's links resolve, nothing remote"
import html.parser, os, sys, urllib.parse
page = sys.argv[1]; base = os.path.dirname(page); text = open(page).read()
assert "http" not in text, "http in the page"
links, scripts = [], []
class P(html.parser.HTMLParser):
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        links.extend(v for k, v in attrs if k in ("href", "src"))
        if tag == "script": scripts.append(a.get("src"))
P().feed(text)
want = ["index_assets/three/three.min.js", "index_assets/three/OrbitControls.js",
        "index_assets/three/GLTFLoader.js", "index_assets/crowd_scene.js", "index_assets/crowd_view.js"]
assert scripts == want, scripts
for l in links:
    assert not l.startswith("/") and "://" not in l, l
    assert os.path.exists(os.path.join(base, urllib.parse.unquote(l))), l
PY
python3 "$CHECK" embed "$C/index_assets" "$C" && ok || bad "crowd_scene.js embeds the crowd's files"
cmp -s "$C/index_assets/crowd_view.js" "$SRC/src/web/crowd_view.js" && ok ||
  bad "index_assets/crowd_view.js is not src/web/crowd_view.js (the binary's embedded copy is stale?)"
find "$RUN" -name '*.tmp.*' | grep -q . && bad "temporary left" || ok

"$GPDM" report -q "$RUN" -o "$RUN/page.html" && [ -s "$RUN/page_assets/crowd_scene.js" ] &&
  grep -q 'src="page_assets/crowd_view.js"' "$RUN/page.html" && ok ||
  bad "report of the run folder: the crowd one folder down gets the 3-D view"
grep -q 'href="crowd/index_assets\|href="page_assets/three' "$RUN/page.html" &&
  bad "the page lists its own assets or the crowd page's among the run's files" || ok
"$GPDM" report -q "$RUN" -o "$RUN/page.html" && grep -c 'page_assets' "$RUN/page.html" | grep -qx 6 &&
  ok || bad "a second report lists its assets folder"

# without three.js: the same page but for the section, which is one line
mkdir "$T/nothree" "$T/pages"
GPDM_THREEJS_DIR="$T/nothree" "$GPDM" report "$C" -o "$T/pages/plain.html" >"$T/o" 2>"$T/e"
rc=$?
[ $rc -eq 0 ] && [ ! -e "$T/pages/plain_assets" ] && [ "$(grep -c 'libjs-three' "$T/pages/plain.html")" -eq 1 ] &&
  ! grep -q '<script' "$T/pages/plain.html" && grep -q '<h2>Pictures</h2>' "$T/pages/plain.html" &&
  grep -q '<h2>Figures and numbers</h2>' "$T/pages/plain.html" && ok ||
  { bad "without three.js: one line, no assets, the rest of the page (rc $rc)"; cat "$T/e"; }
"$GPDM" report -q "$C" -o "$T/pages/full.html" && [ -s "$T/pages/full_assets/crowd_scene.js" ] &&
  diff <(sed -e '/<h2>3-D view<\/h2>/,/libjs-three/d' -e '/made 20/d' "$T/pages/plain.html") \
       <(sed -e '/<h2>3-D view<\/h2>/,/crowd_view.js/d' -e '/made 20/d' "$T/pages/full.html") >"$T/d" &&
  ok || { bad "the pages with and without three.js differ outside the 3-D section"; head "$T/d"; }

mkdir -p "$T/broken" "$T/outside"
cp "$C/crowd.json" "$T/broken/"
printf '{"asset": {"version": "2.0"}, "buffers": [{"uri": "scene.bin"' >"$T/broken/scene.gltf"
"$GPDM" report -q "$T/broken" >"$T/o" 2>&1 && grep -q 'No 3-D view: .*scene.gltf: not valid glTF JSON' "$T/broken/index.html" &&
  [ ! -e "$T/broken/index_assets" ] && ok || { bad "broken scene.gltf: a one-line note"; cat "$T/o"; }
cp "$C/crowd.json" "$T/outside/"
sed 's/"uri": *"scene.bin"/"uri":"..\/crowd\/scene.bin"/' "$C/scene.gltf" >"$T/outside/scene.gltf"
grep -q '"uri":"../crowd/scene.bin"' "$T/outside/scene.gltf" && "$GPDM" report -q "$T/outside" &&
  grep -q 'No 3-D view: .*is not inside its folder' "$T/outside/index.html" && ok ||
  bad "a buffer outside the crowd's folder: a one-line note"

# a scene with awkward names: quotes, '<', '</script>', a tab, a backslash, U+00E9, U+2028
# in the node name; a buffer URI percent-encoded ("tri%20angle.bin"), a data: URI buffer
mkdir -p "$T/odd"
python3 - "$T/odd" <<'PY'
import base64, json, os, struct, sys
d = sys.argv[1]
name = 'agent "\'<x></script>\t\\ \u00e9\u2028'
pos = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1.5, 0)
open(os.path.join(d, "tri angle.bin"), "wb").write(pos)
g = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
     "nodes": [{"name": name, "children": [1]}, {"name": name + ":hip", "mesh": 0}],
     "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
     "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                    "min": [0, 0, 0], "max": [1, 1.5, 0]}],
     "bufferViews": [{"buffer": 0, "byteLength": 36}],
     "buffers": [{"uri": "tri%20angle.bin", "byteLength": 36},
                 {"uri": "data:application/octet-stream;base64," + base64.b64encode(b"abcd").decode(),
                  "byteLength": 4}]}
open(os.path.join(d, "scene.gltf"), "w", encoding="utf-8").write(json.dumps(g, ensure_ascii=False, indent=1))
c = {"frames": 1, "frame_time": 1 / 30, "agents": [{"node": name, "seed": 5, "chain": 0}]}
open(os.path.join(d, "crowd.json"), "w", encoding="utf-8").write(json.dumps(c, ensure_ascii=False))
PY
"$GPDM" report -q "$T/odd" && python3 "$CHECK" embed "$T/odd/index_assets" "$T/odd" && ok ||
  bad "a scene with awkward names and URIs embeds byte for byte"

# --- in headless Chromium ---
CHROME=""
for c in chromium chromium-browser google-chrome; do command -v "$c" >/dev/null && { CHROME=$c; break; }; done
if [ -z "$CHROME" ]; then
  skip_rest "no chromium (the browser checks need it)"
fi
URL="file://$C/index.html"
# WebGL without a GPU: SwiftShader; a profile of its own; the sandbox needs a non-root user
# (WIN, BUDGET: window size and virtual milliseconds the page gets before the dump)
chrome() { # OUT_ARGS... -- HASH
  local args=() hash
  while [ "$1" != "--" ]; do args+=("$1"); shift; done
  hash=$2
  timeout 180 "$CHROME" --headless=new --no-sandbox --disable-gpu --enable-unsafe-swiftshader \
    --use-angle=swiftshader --no-first-run --user-data-dir="$T/profile" --hide-scrollbars \
    --window-size="${WIN:-1280,900}" --enable-logging=stderr --v=0 \
    --virtual-time-budget="${BUDGET:-6000}" "${args[@]}" "$URL#$hash"
}
chrome --dump-dom -- "t=0.5&pause&pick=agent_003" >"$T/pick.html" 2>"$T/pick.err"
python3 "$CHECK" status "$T/pick.html" "$T/pick.err" agents=4 picked=agent_003 playing=False \
  frame=15 'draw_calls=>3' 'pick.tries=>0' >"$T/st.json" && ok ||
  { bad "the page loads, ready, no errors; agent_003 picked by a click"; cat "$T/st.json"; }
python3 "$CHECK" panel "$T/pick.html" "$C/crowd.json" agent_003 && ok ||
  bad "the side panel shows agent_003's figures"
read -r X Y W H < <(python3 -c 'import json,sys; c=json.load(open(sys.argv[1]))["canvas"]; print(c["x"],c["y"],c["w"],c["h"])' "$T/st.json" 2>/dev/null) ||
  { X=0 Y=0 W=0 H=0; }
chrome --screenshot="$T/t0.png" -- "t=0&pause" >/dev/null 2>"$T/t0.err"
chrome --screenshot="$T/t1.png" -- "t=1&pause" >/dev/null 2>"$T/t1.err"
python3 "$CHECK" shot "$T/t0.png" "$T/t1.png" "$X" "$Y" "$W" "$H" && ok ||
  bad "the canvas is drawn and changes with the time"
# playing, it renders frame after frame: more than 2 renders in the budget. SwiftShader draws
# each frame on the CPU, so on a loaded machine (ctest -j, CI) 3 s of virtual time can hold
# only 2; a second try gets 10 s (a view that stopped drawing stays at 2 however long).
drawn=0
for b in 3000 10000; do
  WIN=640,480 BUDGET=$b chrome --dump-dom -- "" >"$T/play.html" 2>"$T/play.err"
  if python3 "$CHECK" status "$T/play.html" "$T/play.err" playing=True picked=None 'renders=>2' >"$T/st2.json"; then
    drawn=1; break
  fi
done
[ $drawn = 1 ] && ok || { bad "played, the view keeps drawing"; cat "$T/st2.json"; }
F=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["frames"])' "$C/crowd.json")
chrome --dump-dom -- "frame=200&pause&pick=nobody" >"$T/none.html" 2>"$T/none.err"
python3 "$CHECK" status "$T/none.html" "$T/none.err" picked=None pick.tries=0 frames="$F" \
  frame=$((200 % F)) >"$T/st3.json" && ok ||
  { bad "#frame= wraps around the frames; an unknown #pick picks nobody"; cat "$T/st3.json"; }

URL="file://$T/odd/index.html" chrome --dump-dom -- "pause" >"$T/odd.html" 2>"$T/odd.err"
python3 "$CHECK" status "$T/odd.html" "$T/odd.err" agents=1 frames=1 'draw_calls=>0' >"$T/st4.json" && ok ||
  { bad "the awkward scene loads in the browser"; cat "$T/st4.json"; }

finish
