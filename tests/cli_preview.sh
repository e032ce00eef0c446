#!/usr/bin/env bash
# Command-line tests of `gpdm preview` and `gpdm report`: a filmstrip PNG of 07_01, an SVG
# that parses as XML, an MP4 when ffmpeg exists (frames and duration checked with ffprobe
# when it exists), a report whose links resolve; bad inputs exit 1 with one line and leave
# no output file.
. "$(dirname "$0")/cli_lib.sh"
need_data cmu/07.asf
tmpdir preview
png_size() { python3 -c "import struct,sys; d=open(sys.argv[1],'rb').read(24); assert d[:8]==b'\x89PNG\r\n\x1a\n'; print('%dx%d'%struct.unpack('>II',d[16:24]))" "$1"; }

# --- good paths ---
"$GPDM" preview -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/out.png" --every 20 2>"$T/e" && [ -s "$T/out.png" ] && ok || { bad "preview png"; cat "$T/e"; }
s=$(png_size "$T/out.png" 2>/dev/null); h=${s#*x}
[ -n "$s" ] && [ "$h" -ge 300 ] && [ "$h" -le 400 ] && ok || bad "png size '$s' (want height ~300 + title)"
"$GPDM" preview -q -m "$D/cmu/07_01.amc" -o "$T/sized.png" --every 40 --size 500x200 2>"$T/e" && [ "$(png_size "$T/sized.png")" = 500x200 ] && [ ! -s "$T/e" ] && ok || bad "--size 500x200 -q"
"$GPDM" preview -q -m "$D/cmu/16_01.amc" -m "$D/cmu/16_05.amc" -o "$T/two.svg" --every 40 --view three-quarter --centred && ok || bad "two motions svg"
python3 -c "import xml.dom.minidom,sys; xml.dom.minidom.parse(sys.argv[1])" "$T/two.svg" && ok || bad "svg parses as XML"
"$GPDM" preview -q -m "$D/cmu/07_01.amc" -o "$T/top.png" --every 30 --view top --overlay && ok || bad "top view"
if command -v ffmpeg >/dev/null 2>&1 || [ -x /usr/bin/ffmpeg ]; then
  "$GPDM" preview -q -m "$D/cmu/07_01.amc" -o "$T/walk.mp4" --size 160x120 --fps 15 && [ -s "$T/walk.mp4" ] && ok || bad "preview mp4"
  if command -v ffprobe >/dev/null 2>&1; then
    out=$(ffprobe -v error -count_frames -select_streams v:0 -show_entries stream=nb_read_frames,width,height,duration -of default=nw=1 "$T/walk.mp4")
    # 316 frames at 120 fps = 2.63 s; at 15 fps that is 40 video frames
    echo "$out" | grep -q '^width=160$' && echo "$out" | grep -q '^height=120$' && ok || bad "mp4 size: $out"
    n=$(echo "$out" | sed -n 's/^nb_read_frames=//p'); dur=$(echo "$out" | sed -n 's/^duration=//p')
    [ "${n:-0}" -ge 38 ] && [ "${n:-0}" -le 42 ] && ok || bad "mp4 frames '$n', want about 40"
    python3 -c "import sys; d=float(sys.argv[1]); assert 2.4 < d < 2.9, d" "$dur" && ok || bad "mp4 duration '$dur', want about 2.63 s"
  else
    echo "SKIP: no ffprobe, mp4 frames/duration not checked"
  fi
  GPDM_FFMPEG=/nonexistent "$GPDM" preview -m "$D/cmu/07_01.amc" -o "$T/noff.mp4" 2>"$T/e"; rc=$?
  [ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "ffmpeg not found" "$T/e" && [ ! -e "$T/noff.mp4" ] && ok || bad "missing ffmpeg: rc $rc, $(cat "$T/e")"
else
  echo "SKIP: no ffmpeg, mp4 output not checked"
fi
# a model's learning curve (PNG of the stated size, not blank; SVG); the report links it
"$GPDM" learn -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" --subsample 4 --iters 30 -o "$T/m.gpdm" && ok || bad "learn a small model"
"$GPDM" preview -q --learning-curve "$T/m.gpdm" -o "$T/curve.png" 2>"$T/e" && [ "$(png_size "$T/curve.png")" = 760x840 ] && [ ! -s "$T/e" ] && ok || { bad "learning curve png 760x840"; cat "$T/e"; }
python3 - "$T/curve.png" <<'PY' && ok || bad "learning curve png is not blank"
import struct, sys, zlib
d = open(sys.argv[1], "rb").read()
i, idat, w = 8, b"", 0
while i < len(d):
    n, t = struct.unpack(">I4s", d[i:i + 8])
    if t == b"IHDR": w = struct.unpack(">I", d[i + 8:i + 12])[0]; bpp = {6: 4, 2: 3}[d[i + 17]]
    if t == b"IDAT": idat += d[i + 8:i + 8 + n]
    i += 12 + n
raw = zlib.decompress(idat)
stride = w * bpp + 1
# distinct byte patterns of filtered rows: a blank picture compresses to a few kinds of row
rows = {raw[k:k + stride] for k in range(0, len(raw), stride)}
assert len(rows) > 200, len(rows)
PY
"$GPDM" preview -q --learning-curve "$T/m.gpdm" -o "$T/curve.svg" && python3 -c "import sys,xml.dom.minidom as m; m.parse(sys.argv[1])" "$T/curve.svg" && ok || bad "learning curve svg"
sed '/^curve /,/^end$/{/^end$/!d}' "$T/m.gpdm" >"$T/old.gpdm"
"$GPDM" preview --learning-curve "$T/old.gpdm" -o "$T/none.png" 2>"$T/e"; rc=$?
[ $rc -eq 1 ] && [ "$(wc -l <"$T/e")" -eq 1 ] && grep -q "^gpdm: $T/old.gpdm: the model holds no learning curve" "$T/e" && [ ! -e "$T/none.png" ] && ok || { bad "model without a curve: exit $rc"; cat "$T/e"; }
"$GPDM" preview --learning-curve "$T/m.gpdm" -m "$D/cmu/07_01.amc" -o "$T/none.png" 2>/dev/null; [ $? -eq 2 ] && ok || bad "--learning-curve with -m is a usage error"
# one scale, in metres: the clip (ASF units), a crowd agent (BVH in metres), the clip through
# `gpdm convert` (BVH in the ASF's unit) and a third-party BVH (centimetres) are drawn with
# figures of one height, within 20 % (each row's height in pixels, from the PNG)
fig_heights() { # PNG ROWS: per filmstrip row (title 34 px, rows of equal height) the height
  # in px of its coloured pixels right of the row labels
  python3 - "$1" "$2" <<'PY'
import struct, sys, zlib
d = open(sys.argv[1], "rb").read()
i, idat = 8, b""
while i < len(d):
    n, t = struct.unpack(">I4s", d[i:i + 8])
    if t == b"IHDR": w, h = struct.unpack(">II", d[i + 8:i + 16]); bpp = {6: 4, 2: 3}[d[i + 17]]
    if t == b"IDAT": idat += d[i + 8:i + 8 + n]
    i += 12 + n
raw, s, prev, rows = zlib.decompress(idat), w * bpp, bytearray(w * bpp), []
for y in range(h):
    f, line = raw[y * (s + 1)], bytearray(raw[y * (s + 1) + 1:(y + 1) * (s + 1)])
    for x in range(s):
        a = line[x - bpp] if x >= bpp else 0
        b, c = prev[x], (prev[x - bpp] if x >= bpp else 0)
        if f == 1: line[x] = (line[x] + a) & 255
        elif f == 2: line[x] = (line[x] + b) & 255
        elif f == 3: line[x] = (line[x] + (a + b) // 2) & 255
        elif f == 4:
            p = a + b - c; pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            line[x] = (line[x] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
    rows.append(line); prev = line
nr = int(sys.argv[2]); rh = (h - 34) // nr; out = []
for r in range(nr):
    ys = [y for y in range(34 + r * rh, 34 + (r + 1) * rh)
          if any(max(rows[y][x:x + 3]) - min(rows[y][x:x + 3]) > 40 for x in range(bpp * (w // 4), bpp * w, bpp))]
    out.append(ys[-1] - ys[0] + 1 if ys else 0)
print(" ".join(map(str, out)))
PY
}
same_height() { # "H0 H1 ...": every height within 20 % of the first
  python3 -c "import sys; h=[int(v) for v in sys.argv[1].split()]; assert h[0] > 100 and all(abs(v / h[0] - 1) < 0.2 for v in h), h" "$1"
}
"$GPDM" crowd "$T/m.gpdm" -n 1 -T 60 --seed 1 --no-previews -q -o "$T/crowd" && [ -s "$T/crowd/agents/agent_000.bvh" ] && ok || bad "crowd of one agent"
"$GPDM" convert -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -o "$T/native.bvh" && ok || bad "convert to BVH (native units)"
"$GPDM" preview -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -m "$T/crowd/agents/agent_000.bvh" -m "$T/native.bvh" --every 20 -o "$T/units.png" 2>"$T/e" && ok || { bad "clip + agent + BVH preview"; cat "$T/e"; }
hs=$(fig_heights "$T/units.png" 3) && same_height "$hs" && ok || bad "clip, agent (m) and BVH (ASF units) drawn at one scale: heights '$hs' px"
grep -q "agent_000.bvh: BVH unit taken as m (1 unit = 1 m" "$T/e" && grep -q "native.bvh: BVH unit taken as cmu " "$T/e" && [ "$(grep -c 'BVH unit taken' "$T/e")" -eq 2 ] && ok || { bad "unit guesses reported"; cat "$T/e"; }
if [ -f "$D/bvh/10_01.bvh" ] && [ -f "$D/cmu/10.asf" ]; then
  "$GPDM" preview -q -a "$D/cmu/10.asf" -m "$D/cmu/10_01.amc" -m "$D/bvh/10_01.bvh" --every 40 -o "$T/units10.png" 2>"$T/e" && [ ! -s "$T/e" ] && ok || { bad "subject 10: ASF + third-party BVH preview -q"; cat "$T/e"; }
  hs=$(fig_heights "$T/units10.png" 2) && same_height "$hs" && ok || bad "subject 10 ASF and third-party BVH (cm) at one scale: heights '$hs' px"
else
  echo "SKIP: no $D/bvh/10_01.bvh, third-party BVH not checked"
fi
# --bvh-unit overrides the guess: the agent read as centimetres is drawn a hundredth as tall
"$GPDM" preview -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -m "$T/crowd/agents/agent_000.bvh" --bvh-unit cm --every 20 -o "$T/units_cm.png" && ok || bad "--bvh-unit cm"
hs=$(fig_heights "$T/units_cm.png" 2) && python3 -c "import sys; h=[int(v) for v in sys.argv[1].split()]; assert h[0] > 100 and h[1] < 0.1 * h[0], h" "$hs" && ok || bad "--bvh-unit cm: heights '$hs' px, want the agent tiny"
"$GPDM" preview -q -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -m "$T/native.bvh" --bvh-unit 0.0564444 --every 20 -o "$T/units_n.png" && hs=$(fig_heights "$T/units_n.png" 2) && same_height "$hs" && ok || bad "--bvh-unit 0.0564444: heights '$hs' px"
for u in furlong 0 -1 1cm; do
  "$GPDM" preview -m "$T/native.bvh" --bvh-unit "$u" -o "$T/y.png" 2>/dev/null; [ $? -eq 2 ] && [ ! -e "$T/y.png" ] && ok || bad "--bvh-unit $u is a usage error"
done
"$GPDM" preview --help | grep -q -- "--bvh-unit U" && ok || bad "--bvh-unit in --help"
rm -rf "$T/old.gpdm" "$T/m.gpdm" "$T/crowd" "$T"/units*.png "$T/native.bvh"
# report over the folder (pictures two folder levels down are gathered too, three are not)
mkdir -p "$T/run/previews/deeper"
cp "$T/curve.png" "$T/run/previews/two_down.png"
cp "$T/curve.png" "$T/run/previews/deeper/three_down.png"
"$GPDM" report -q "$T" && [ -s "$T/index.html" ] && ok || bad "report"
grep -q 'run/previews/two_down.png' "$T/index.html" && ! grep -q 'three_down.png' "$T/index.html" &&
  ok || bad "report gathers two folder levels, not three"
python3 - "$T/index.html" <<'PY' && ok || bad "report links resolve, no http"
import html.parser, os, sys, urllib.parse
page = sys.argv[1]; base = os.path.dirname(page); text = open(page).read()
assert "http" not in text, "http in report"
links = []
class P(html.parser.HTMLParser):
    def handle_starttag(self, tag, attrs):
        links.extend(v for k, v in attrs if k in ("href", "src"))
P().feed(text)
assert len(links) >= 6, links
for l in links:
    assert not l.startswith("/") and "://" not in l, l
    assert os.path.exists(os.path.join(base, urllib.parse.unquote(l))), l
PY
"$GPDM" preview --help | grep -q usage && "$GPDM" report --help | grep -q usage && ok || bad "--help"
"$GPDM" --help | grep -q preview && ok || bad "preview listed in gpdm --help"

# --- bad inputs: one line, exit 1, no output ---
expect_fail() { # description, expected regex on the one stderr line, output path, command...
  local what=$1 re=$2 outp=$3; shift 3
  "$@" >"$T/o" 2>"$T/e"; local rc=$?
  local lines; lines=$(wc -l <"$T/e")
  if [ $rc -ne 1 ]; then bad "$what: exit $rc, want 1"; cat "$T/e"; return; fi
  if [ "$lines" -ne 1 ]; then bad "$what: $lines stderr lines, want 1"; cat "$T/e"; return; fi
  if ! grep -Eq "^gpdm: $re" "$T/e"; then bad "$what: message '$(cat "$T/e")' does not match '$re'"; return; fi
  if [ -n "$outp" ] && [ -e "$outp" ]; then bad "$what: left output $outp"; return; fi
  if ls "$T"/*.tmp.* >/dev/null 2>&1; then bad "$what: left a temporary file"; return; fi
  ok
}
head -c 3000 "$D/cmu/07_01.amc" >"$T/trunc.amc"
expect_fail "truncated amc" "$T/trunc.amc:[0-9]+: " "$T/x.png" "$GPDM" preview -a "$D/cmu/07.asf" -m "$T/trunc.amc" -o "$T/x.png"
expect_fail "missing motion" "$T/nope.amc: " "$T/x.png" "$GPDM" preview -a "$D/cmu/07.asf" -m "$T/nope.amc" -o "$T/x.png"
expect_fail "second motion bad" "$T/trunc.amc:[0-9]+: " "$T/x.png" "$GPDM" preview -a "$D/cmu/07.asf" -m "$D/cmu/07_01.amc" -m "$T/trunc.amc" -o "$T/x.png"
expect_fail "unknown output type" "$T/x.gif: unknown output type" "$T/x.gif" "$GPDM" preview -m "$D/cmu/07_01.amc" -o "$T/x.gif"
expect_fail "output folder missing" "$T/no/x.png: cannot create" "$T/no/x.png" "$GPDM" preview -m "$D/cmu/07_01.amc" -o "$T/no/x.png"
sed 's/lfemur/lfemurX/' "$D/cmu/07.asf" >"$T/wrong.asf"
expect_fail "amc vs wrong skeleton" "[^ ]*(wrong.asf|07_01.amc):[0-9]+: .*skeleton" "$T/x.png" "$GPDM" preview -a "$T/wrong.asf" -m "$D/cmu/07_01.amc" -o "$T/x.png"
expect_fail "report of a missing folder" "$T/nofolder: " "" "$GPDM" report "$T/nofolder"
echo keep >"$T/keep.png"
"$GPDM" preview -a "$D/cmu/07.asf" -m "$T/trunc.amc" -o "$T/keep.png" 2>/dev/null
[ "$(cat "$T/keep.png")" = keep ] && ok || bad "failing preview changed an existing output"
# usage errors exit 2
"$GPDM" preview -o "$T/y.png" 2>/dev/null; [ $? -eq 2 ] && ok || bad "missing -m is a usage error"
"$GPDM" preview -m "$D/cmu/07_01.amc" --every 0 -o "$T/y.png" 2>/dev/null; [ $? -eq 2 ] && [ ! -e "$T/y.png" ] && ok || bad "--every 0 is a usage error"
"$GPDM" preview -m "$D/cmu/07_01.amc" --view diagonal -o "$T/y.png" 2>/dev/null; [ $? -eq 2 ] && ok || bad "bad --view is a usage error"
"$GPDM" preview -m "$D/cmu/07_01.amc" --size 10by10 -o "$T/y.png" 2>/dev/null; [ $? -eq 2 ] && ok || bad "bad --size is a usage error"
"$GPDM" report 2>/dev/null; [ $? -eq 2 ] && ok || bad "report without folder is a usage error"

finish
