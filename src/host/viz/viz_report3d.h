/* viz_report3d: the interactive 3-D view of a crowd on the report page (viz_report.c).
 * Owner: viz.
 *
 * WHAT THE PAGE GETS. A section "3-D view" in which three.js (r111, Debian's libjs-three)
 * plays the crowd's own scene.gltf: orbit, play/pause, a time slider, and a click on an
 * agent highlights it and shows its figures from crowd.json (seed, chain diagnostics,
 * quality, variety, foot lock). The page's script is src/web/crowd_view.js (and its style
 * sheet crowd_view.css), embedded into the binary at build time (viz_web_sources.h).
 *
 * WHY THE SCENE IS EMBEDDED IN A SCRIPT. A page opened from file:// may not fetch() or
 * XMLHttpRequest its neighbours (browsers refuse them), but it may load <script src>. So
 * the scene travels as a script, PAGE_assets/crowd_scene.js, that sets
 * window.GPDM_CROWD_SCENE = {gltf: the text of scene.gltf, crowd: the text of crowd.json,
 * files: {URI: base64 of each file the glTF's buffers and images name}}; the page puts the
 * buffers back as data: URIs and hands the glTF to THREE.GLTFLoader.parse. The view thus
 * shows exactly the file the user gets (bones or skinned bodies alike), and opens offline.
 *
 * FILES. Beside the page (out_path), in the folder PAGE_assets/ (index.html ->
 * index_assets/): three/three.min.js, three/OrbitControls.js, three/GLTFLoader.js (copies
 * from GPDM_THREEJS_DIR, else /usr/share/javascript/three: the page needs no network),
 * crowd_view.js, crowd_view.css and crowd_scene.js; each written atomically. Without
 * three.js the section is one line saying the view needs libjs-three, and nothing is
 * written: that is not an error. */
#ifndef GPDM_VIZ_REPORT3D_H
#define GPDM_VIZ_REPORT3D_H

#include <stddef.h>
#include <stdio.h>

#include "core/gpdm_status.h"

/* The default three.js folder (Debian's libjs-three); GPDM_THREEJS_DIR overrides it. */
#define GPDM_REPORT3D_THREEJS_DIR "/usr/share/javascript/three"

/* The most bytes of glTF, buffers and crowd.json the page embeds (a larger scene gets a
 * one-line note instead of the view: the browser would hold it several times over). */
#define GPDM_REPORT3D_MAX_BYTES (192u * 1024u * 1024u)

/* out[n] = the assets folder of the page at page_path: the path without its extension,
 * plus "_assets" ("run/index.html" -> "run/index_assets"). */
void gpdm_viz_report3d_assets_dir(const char *page_path, char *out /* OUT */, size_t n);

/* 1 when the folder name in dir is a page's assets folder: it ends in "_assets" and the
 * page (the name without it, plus ".html" or ".htm") is beside it; the report lists no
 * such folder. */
int gpdm_viz_report3d_is_assets(const char *dir, const char *name);

/* The crowd folder of the run folder root (absolute): root itself when it holds both
 * crowd.json and scene.gltf, else the first of its subfolders (by name) that does.
 * Returns 1 and fills out[n] (absolute), or 0 when none. */
int gpdm_viz_report3d_find(const char *root, char *out /* OUT */, size_t n);

/* Writes the 3-D section of the crowd in crowd_dir into the page f: its assets into
 * assets_dir (made if missing), linked from the page as assets_rel (the folder's name
 * relative to the page's folder, no trailing '/'). Without three.js, or with a scene it
 * cannot embed (unreadable or invalid scene.gltf, a buffer outside crowd_dir, more than
 * GPDM_REPORT3D_MAX_BYTES), the section is one line saying why. Errors: GPDM_ERR_IO
 * (an asset cannot be written), GPDM_ERR_NOMEM. */
int gpdm_viz_report3d_put(FILE *f, const char *crowd_dir, const char *assets_dir,
                          const char *assets_rel, gpdm_err *err);

#endif
