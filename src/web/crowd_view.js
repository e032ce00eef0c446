/* crowd_view.js: the interactive 3-D view of a crowd on a gpdm report page (three.js r111).
 *
 * The page (src/host/viz/viz_report3d.c) loads, in order: three.min.js, OrbitControls.js,
 * GLTFLoader.js (copies of Debian's libjs-three beside the page), crowd_scene.js (the
 * crowd's scene) and this file, and holds an empty <div id="gpdm3d">, which this file fills.
 *
 * The scene comes as a script, not as files to fetch: a page opened from file:// may not
 * fetch() or XMLHttpRequest its neighbours, but may load scripts. crowd_scene.js sets
 * window.GPDM_CROWD_SCENE = {gltf: "text of scene.gltf", crowd: "text of crowd.json",
 * files: {URI: "base64 of the file"}}. The glTF's buffers (and images) are put back as
 * data: URIs and the unchanged glTF goes to THREE.GLTFLoader.parse, so the view shows
 * exactly the file the user gets: bone meshes or skinned bodies alike.
 *
 * What a person can do: orbit (drag), pan (right-drag), zoom (wheel); play/pause (button,
 * space); scrub the time (slider, arrow keys step a frame); click an agent: it is
 * highlighted (emissive tint, a ring on the ground) and the side panel shows its figures
 * from crowd.json (seed, chain diagnostics, quality, variety, foot lock); the list picks
 * one too. Picking casts the mouse's ray against every agent's bones (joint to parent
 * joint, the glTF's node tree or its skin's joints) and takes the nearest bone within
 * PICK_RADIUS_M of the ray: it works for skinned meshes, whose triangles three.js r111
 * raycasts in their bind pose only.
 *
 * The URL's hash sets the view for links and tests: #t=SECONDS or #frame=N (the time),
 * &pause (do not play), &pick=NAME (a simulated click at the agent's projected bones,
 * through the same click handler and ray cast as a person's). The view's state is kept
 * as JSON in the hidden <pre id="gpdm3d-status"> (state loading|ready|error, errors and
 * warnings of the page, frame, picked agent, the canvas's rectangle, draw calls), which
 * the tests read (tests/cli_report_3d.sh).
 *
 * Per frame, while playing: the mixer's time, the ring's position and one render; no
 * objects are made per frame. Paused, it renders only when something changes. */
(function () {
    'use strict';

    var PICK_RADIUS_M = 0.1; /* how close to a bone the mouse's ray must pass */
    var HIGHLIGHT = 0xff3a00;  /* linear: an orange once gamma-encoded */
    var BACKGROUND = 0xdcdad4; /* the clear colour (shown as is) */
    var GROUND = 0x4a4843;     /* linear, lit and gamma-encoded: a mid grey */

    var host = document.getElementById('gpdm3d');
    if (!host) return;

    /* ---- the status the tests read ------------------------------------------------- */
    var status = {state: 'loading', errors: [], warnings: [], agents: 0, frames: 0,
                  frame: 0, time: 0, playing: false, picked: null, renders: 0};
    var statusEl = document.createElement('pre');
    statusEl.id = 'gpdm3d-status';
    statusEl.hidden = true;

    function publish() {
        if (ready) {
            var r = canvas.getBoundingClientRect(); /* on the page, for screenshot tests */
            status.canvas = {x: r.left + window.scrollX, y: r.top + window.scrollY,
                             w: r.width, h: r.height};
            status.frame = lastFrame;
            status.time = t;
            status.playing = playing;
        }
        statusEl.textContent = JSON.stringify(status);
        host.setAttribute('data-state', status.state);
    }

    function argText(args) {
        return Array.prototype.map.call(args, function (a) {
            return a instanceof Error ? a.message : String(a);
        }).join(' ');
    }

    var msgEl = null;

    function fail(text) {
        status.state = 'error';
        status.errors.push(text);
        if (msgEl) {
            msgEl.textContent = 'The 3-D view failed: ' + text;
            msgEl.hidden = false;
        }
        publish();
    }

    window.addEventListener('error', function (e) {
        fail('script error: ' + e.message + ' (' + e.filename + ':' + e.lineno + ')');
    });
    window.addEventListener('unhandledrejection', function (e) {
        fail('unhandled: ' + (e.reason && e.reason.message ? e.reason.message : e.reason));
    });
    var consoleError = console.error, consoleWarn = console.warn;
    console.error = function () {
        status.errors.push(argText(arguments));
        publish();
        consoleError.apply(console, arguments);
    };
    console.warn = function () {
        status.warnings.push(argText(arguments));
        publish();
        consoleWarn.apply(console, arguments);
    };

    /* ---- the page's elements ------------------------------------------------------- */
    function el(tag, cls, text) {
        var e = document.createElement(tag);
        if (cls) e.className = cls;
        if (text !== undefined) e.textContent = text;
        return e;
    }

    host.textContent = '';
    var main = el('div', 'g3-main');
    var stage = el('div', 'g3-stage');
    var canvas = el('canvas', 'g3-canvas');
    msgEl = el('div', 'g3-msg', 'Loading the crowd ...');
    stage.tabIndex = 0;
    stage.appendChild(canvas);
    stage.appendChild(msgEl);
    var bar = el('div', 'g3-bar');
    var playBtn = el('button', 'g3-play', 'Play');
    playBtn.type = 'button';
    var slider = el('input', 'g3-time');
    slider.type = 'range';
    slider.min = '0';
    slider.step = '1';
    slider.value = '0';
    slider.setAttribute('aria-label', 'time (frame)');
    var clockEl = el('span', 'g3-clock', '');
    var listEl = el('select', 'g3-list');
    listEl.setAttribute('aria-label', 'agent');
    bar.appendChild(playBtn);
    bar.appendChild(slider);
    bar.appendChild(clockEl);
    bar.appendChild(listEl);
    var help = el('p', 'g3-help', 'drag: orbit \u00b7 right-drag: pan \u00b7 wheel: zoom \u00b7 ' +
                  'click an agent: its figures \u00b7 space: play/pause \u00b7 \u2190 \u2192: a frame');
    main.appendChild(stage);
    main.appendChild(bar);
    main.appendChild(help);
    var panel = el('aside', 'g3-panel');
    panel.id = 'gpdm3d-panel';
    host.appendChild(main);
    host.appendChild(panel);
    host.appendChild(statusEl);
    publish();

    /* ---- the hash: #t=S | #frame=N, &pause, &pick=NAME ------------------------------ */
    function parseHash() {
        var o = {};
        location.hash.replace(/^#/, '').split('&').forEach(function (kv) {
            if (!kv) return;
            var i = kv.indexOf('=');
            var k = decodeURIComponent(i < 0 ? kv : kv.slice(0, i));
            o[k] = i < 0 ? '' : decodeURIComponent(kv.slice(i + 1));
        });
        return o;
    }

    /* ---- the scene's data ---------------------------------------------------------- */
    var data = window.GPDM_CROWD_SCENE;
    if (!window.THREE || !THREE.GLTFLoader || !THREE.OrbitControls) {
        fail('three.js, GLTFLoader or OrbitControls did not load');
        return;
    }
    if (!data) {
        fail('crowd_scene.js did not load');
        return;
    }
    var crowd, gltfJson;
    try {
        crowd = JSON.parse(data.crowd);
        gltfJson = JSON.parse(data.gltf);
    } catch (e) {
        fail('scene data: ' + e.message);
        return;
    }

    /* the glTF's buffers and images as data: URIs of the embedded files */
    function embedFiles(json, files) {
        var mime = {png: 'image/png', jpg: 'image/jpeg', jpeg: 'image/jpeg'};
        ['buffers', 'images'].forEach(function (kind) {
            (json[kind] || []).forEach(function (b) {
                if (typeof b.uri !== 'string' || !Object.prototype.hasOwnProperty.call(files, b.uri))
                    return;
                var ext = b.uri.split('.').pop().toLowerCase();
                b.uri = 'data:' + (mime[ext] || 'application/octet-stream') + ';base64,' +
                        files[b.uri];
            });
        });
    }
    embedFiles(gltfJson, data.files || {});

    var renderer;
    try {
        renderer = new THREE.WebGLRenderer({canvas: canvas, antialias: true});
    } catch (e) {
        fail('WebGL is not available in this browser (' + e.message + ')');
        return;
    }
    renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
    renderer.setClearColor(BACKGROUND);
    renderer.gammaOutput = true;
    renderer.gammaFactor = 2.2;

    var scene = new THREE.Scene();
    var camera = new THREE.PerspectiveCamera(40, 16 / 9, 0.05, 500);
    var controls = new THREE.OrbitControls(camera, renderer.domElement);
    controls.enableKeys = false; /* the arrow keys step frames */
    scene.add(new THREE.HemisphereLight(0xffffff, 0x5f5a50, 0.75));
    var sun = new THREE.DirectionalLight(0xffffff, 0.6);
    scene.add(sun);

    /* state */
    var agents = [];      /* {name, info, root, joints, segs, mats, colour} */
    var mixer = null;
    var frameTime = crowd.frame_time > 0 ? crowd.frame_time : 1 / 30;
    var frames = 1, duration = 0, t = 0, playing = false, dirty = true, ready = false;
    var selected = null;
    var highlightColour = new THREE.Color(HIGHLIGHT);
    var ring = null;
    var clock = new THREE.Clock();
    var raycaster = new THREE.Raycaster();
    var ndc = new THREE.Vector2();
    var va = new THREE.Vector3(), vb = new THREE.Vector3(), vp = new THREE.Vector3();
    var lastFrame = -1;

    /* ---- loading ------------------------------------------------------------------- */
    new THREE.GLTFLoader().parse(JSON.stringify(gltfJson), '', function (gltf) {
        var nodeDefs = gltfJson.nodes || [];
        Promise.all(nodeDefs.map(function (d, i) {
            return gltf.parser.getDependency('node', i);
        })).then(function (nodes) {
            setup(gltf, nodes);
        }).catch(function (e) {
            fail('scene set-up: ' + (e && e.message ? e.message : e));
        });
    }, function (e) {
        fail('glTF: ' + (e && e.message ? e.message : e));
    });

    /* The agents: crowd.json's group nodes (agents[].node), else the scene's root nodes
     * without a mesh. An agent's parts: the nodes under its group node, and a skinned body
     * anywhere else in the scene whose skin's joints are under it (the skinned scene keeps
     * the bodies as scene roots). Its joints: its skins' joints, else its nodes without a
     * mesh; its bones: (parent joint, joint); its materials: its own copies, to tint it. */
    function findAgents(nodes) {
        var defs = gltfJson.nodes || [], byName = {}, list = [];
        defs.forEach(function (d, i) {
            if (typeof d.name === 'string' && !(d.name in byName)) byName[d.name] = i;
        });
        (crowd.agents || []).forEach(function (info) {
            if (byName[info.node] !== undefined)
                list.push({name: info.node, info: info, node: byName[info.node]});
        });
        if (!list.length) {
            var sceneDef = (gltfJson.scenes || [])[gltfJson.scene || 0] || {};
            (sceneDef.nodes || []).forEach(function (ni) {
                if (defs[ni].mesh !== undefined) return;
                var k = list.length;
                list.push({name: defs[ni].name || 'agent ' + k, info: (crowd.agents || [])[k] || {},
                           node: ni});
            });
        }
        var objIndex = new Map(), owner = {};
        nodes.forEach(function (o, i) { objIndex.set(o, i); });
        list.forEach(function (a, k) {
            a.root = nodes[a.node];
            a.parts = [a.root];
            a.skinJoints = [];
            a.root.traverse(function (o) {
                var i = objIndex.get(o);
                if (i !== undefined && owner[i] === undefined) owner[i] = k;
            });
        });
        defs.forEach(function (d, i) {
            var skin = d.skin !== undefined && (gltfJson.skins || [])[d.skin];
            if (!skin || !skin.joints || !skin.joints.length) return;
            var a = list[owner[skin.joints[0]]];
            if (!a) return;
            if (owner[i] === undefined) a.parts.push(nodes[i]);
            skin.joints.forEach(function (j) { a.skinJoints.push(nodes[j]); });
        });
        return list.map(function (a) { return makeAgent(a, objIndex); });
    }

    function makeAgent(a, objIndex) {
        var plain = [];
        a.root.traverse(function (o) {
            var i = objIndex.get(o);
            if (o === a.root || i === undefined) return;
            var d = gltfJson.nodes[i];
            if (d.mesh === undefined && d.camera === undefined) plain.push(o);
        });
        var joints = a.skinJoints.length ? Array.from(new Set(a.skinJoints)) : plain;
        var set = new Set(joints), segs = [];
        joints.forEach(function (j) {
            if (set.has(j.parent)) segs.push([j.parent, j]);
        });
        var copies = new Map(), mats = [];
        var one = function (m) {
            if (!copies.has(m)) {
                var c = m.clone();
                copies.set(m, c);
                mats.push(c);
            }
            return copies.get(m);
        };
        a.parts.forEach(function (part) {
            part.traverse(function (o) {
                if (!o.isMesh) return;
                /* three.js r111 bounds a skinned mesh by its bind pose: never cull it */
                if (o.isSkinnedMesh) o.frustumCulled = false;
                o.material = Array.isArray(o.material) ? o.material.map(one) : one(o.material);
            });
        });
        var colours = mats.map(function (m) { return m.color ? m.color.clone() : null; });
        return {name: a.name, info: a.info, root: a.root, joints: joints, segs: segs,
                mats: mats, colours: colours,
                colour: colours[0] ? '#' + colours[0].getHexString() : '#888'};
    }

    function setup(gltf, nodes) {
        agents = findAgents(nodes);
        scene.add(gltf.scene);
        mixer = new THREE.AnimationMixer(gltf.scene);
        duration = 0;
        gltf.animations.forEach(function (clip) {
            mixer.clipAction(clip).play();
            duration = Math.max(duration, clip.duration);
        });
        frames = crowd.frames > 0 ? crowd.frames : Math.round(duration / frameTime) + 1;
        slider.max = String(frames - 1);
        frame(gltf.scene);
        ring = new THREE.Mesh(new THREE.RingBufferGeometry(0.3, 0.4, 48),
                              new THREE.MeshBasicMaterial({color: HIGHLIGHT, side: THREE.DoubleSide,
                                                           transparent: true, opacity: 0.9,
                                                           depthWrite: false}));
        ring.rotation.x = -Math.PI / 2;
        ring.visible = false;
        scene.add(ring);
        fillList();
        showCrowd();
        status.agents = agents.length;
        status.frames = frames;
        msgEl.hidden = true;
        var h = parseHash();
        var t0 = h.frame !== undefined ? Number(h.frame) * frameTime : Number(h.t || 0);
        setTime(isFinite(t0) ? t0 : 0);
        setPlaying(h.pause === undefined);
        window.addEventListener('resize', resize);
        resize();
        ready = true;
        render();
        status.state = status.errors.length ? 'error' : 'ready';
        if (h.pick !== undefined) selfPick(h.pick);
        publish();
        requestAnimationFrame(tick);
    }

    /* the camera on the crowd's whole path, the ground grid under it */
    function frame(root) {
        var box = new THREE.Box3();
        [0, 0.5, 1].forEach(function (f) {
            mixer.setTime(f * duration);
            root.updateMatrixWorld(true);
            agents.forEach(function (a) {
                a.joints.forEach(function (j) { box.expandByPoint(va.setFromMatrixPosition(j.matrixWorld)); });
            });
        });
        if (box.isEmpty()) box.setFromObject(root);
        if (box.isEmpty()) box.set(new THREE.Vector3(-1, 0, -1), new THREE.Vector3(1, 2, 1));
        var c = box.getCenter(new THREE.Vector3()), s = box.getSize(new THREE.Vector3());
        var size = 2 * Math.ceil((Math.max(s.x, s.z) + 4) / 2);
        var grid = new THREE.GridHelper(size, size, 0x3a3833, 0x6e6b64);
        grid.position.set(Math.round(c.x), 0, Math.round(c.z));
        scene.add(grid);
        var ground = new THREE.Mesh(new THREE.PlaneBufferGeometry(size, size),
                                    new THREE.MeshLambertMaterial({color: GROUND}));
        ground.rotation.x = -Math.PI / 2;
        ground.position.set(grid.position.x, -0.003, grid.position.z);
        scene.add(ground);
        var radius = Math.max(0.5 * Math.sqrt(s.x * s.x + s.y * s.y + s.z * s.z), 1);
        var dist = 0.8 * radius / Math.sin(THREE.Math.degToRad(camera.fov / 2));
        var az = THREE.Math.degToRad(32), el = THREE.Math.degToRad(24);
        controls.target.set(c.x, Math.min(c.y, 1), c.z);
        camera.position.set(c.x + dist * Math.cos(el) * Math.sin(az), c.y + dist * Math.sin(el),
                            c.z + dist * Math.cos(el) * Math.cos(az));
        camera.far = 20 * dist + size;
        camera.updateProjectionMatrix();
        controls.maxDistance = 10 * dist;
        controls.update();
        sun.position.set(c.x + 4, 8, c.z + 6);
        sun.target.position.copy(c);
        scene.add(sun.target);
    }

    /* ---- time ---------------------------------------------------------------------- */
    function setTime(nt) {
        var period = frames * frameTime;
        t = ((nt % period) + period) % period;
        mixer.setTime(Math.min(t, duration));
        var f = Math.min(frames - 1, Math.round(t / frameTime));
        if (f !== lastFrame) {
            lastFrame = f;
            slider.value = String(f);
            clockEl.textContent = 'frame ' + f + ' / ' + (frames - 1) + ' \u00b7 ' +
                                  t.toFixed(2) + ' s of ' + (period - frameTime).toFixed(2) + ' s';
        }
        dirty = true;
    }

    function setPlaying(on) {
        playing = on;
        playBtn.textContent = on ? 'Pause' : 'Play';
        clock.getDelta();
        if (ready) publish();
    }

    playBtn.addEventListener('click', function () { setPlaying(!playing); });
    slider.addEventListener('input', function () {
        if (playing) setPlaying(false);
        setTime(Number(slider.value) * frameTime);
        publish();
    });
    stage.addEventListener('keydown', function (e) {
        if (!ready) return;
        if (e.key === ' ') setPlaying(!playing);
        else if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') {
            if (playing) setPlaying(false);
            setTime((lastFrame + (e.key === 'ArrowLeft' ? -1 : 1)) * frameTime);
        } else return;
        e.preventDefault();
    });
    controls.addEventListener('change', function () { dirty = true; });

    /* ---- drawing ------------------------------------------------------------------- */
    function resize() {
        var w = Math.max(stage.clientWidth, 1), h = Math.max(stage.clientHeight, 1);
        renderer.setSize(w, h, false);
        camera.aspect = w / h;
        camera.updateProjectionMatrix();
        dirty = true;
    }

    function render() {
        if (selected && selected.joints.length) {
            selected.root.updateMatrixWorld(true);
            va.setFromMatrixPosition(selected.joints[0].matrixWorld);
            ring.position.set(va.x, 0.004, va.z);
        }
        var t0 = performance.now();
        renderer.render(scene, camera);
        status.render_ms = Math.round((performance.now() - t0) * 100) / 100;
        status.renders++;
        status.draw_calls = renderer.info.render.calls;
        status.triangles = renderer.info.render.triangles;
        dirty = false;
    }

    var published = -1;

    function tick() {
        requestAnimationFrame(tick);
        var dt = clock.getDelta();
        if (playing) setTime(t + Math.min(dt, 0.25));
        if (dirty) render();
        if (playing && Math.floor(lastFrame / 10) !== published) {
            published = Math.floor(lastFrame / 10); /* the status follows the time: 3 a second */
            publish();
        }
    }

    /* ---- picking ------------------------------------------------------------------- */
    /* the agent whose bone passes nearest the camera along the ray through (x, y), within
     * PICK_RADIUS_M of it; null when none */
    function pickAt(clientX, clientY) {
        var r = canvas.getBoundingClientRect();
        ndc.set((clientX - r.left) / r.width * 2 - 1, -(clientY - r.top) / r.height * 2 + 1);
        raycaster.setFromCamera(ndc, camera);
        var ray = raycaster.ray, best = null, bestAlong = Infinity;
        scene.updateMatrixWorld();
        for (var i = 0; i < agents.length; i++) {
            var segs = agents[i].segs;
            for (var k = 0; k < segs.length; k++) {
                va.setFromMatrixPosition(segs[k][0].matrixWorld);
                vb.setFromMatrixPosition(segs[k][1].matrixWorld);
                if (ray.distanceSqToSegment(va, vb, vp) > PICK_RADIUS_M * PICK_RADIUS_M) continue;
                var along = vp.distanceTo(ray.origin);
                if (along < bestAlong) {
                    bestAlong = along;
                    best = agents[i];
                }
            }
        }
        return best;
    }

    var down = null;
    canvas.addEventListener('pointerdown', function (e) {
        down = {x: e.clientX, y: e.clientY};
        stage.focus(); /* for the keys (OrbitControls keeps the mouse's default from it) */
    });
    canvas.addEventListener('click', function (e) {
        var moved = down && Math.abs(e.clientX - down.x) + Math.abs(e.clientY - down.y) > 4;
        down = null;
        if (!ready || moved) return; /* a drag orbits, it does not pick */
        select(pickAt(e.clientX, e.clientY));
    });
    listEl.addEventListener('change', function () {
        select(listEl.selectedIndex > 0 ? agents[listEl.selectedIndex - 1] : null);
    });

    /* the selected agent a turns the highlight's colour; the others fade while one is */
    function highlight(a) {
        agents.forEach(function (x) {
            var fade = a && x !== a;
            x.mats.forEach(function (m, i) {
                if (m.color) m.color.copy(x === a ? highlightColour : x.colours[i]);
                if (m.emissive) m.emissive.setHex(x === a ? 0x401800 : 0x000000);
                m.transparent = fade;
                m.opacity = fade ? 0.25 : 1;
                m.depthWrite = !fade;
                m.needsUpdate = true;
            });
        });
    }

    function select(a) {
        selected = a;
        highlight(a);
        ring.visible = !!a;
        listEl.selectedIndex = a ? agents.indexOf(a) + 1 : 0;
        if (a) showAgent(a);
        else showCrowd();
        status.picked = a ? a.name : null;
        dirty = true;
        publish();
    }

    /* #pick=NAME: a click (pointer down, click) at the screen point of one of the agent's
     * bones (longest first) where the ray finds this agent, through the canvas's handlers */
    function selfPick(name) {
        var a = null;
        agents.forEach(function (x) { if (x.name === name) a = x; });
        status.pick = {requested: name, tries: 0, x: null, y: null};
        if (!a) return;
        scene.updateMatrixWorld();
        var r = canvas.getBoundingClientRect();
        var pts = a.segs.map(function (s) {
            var p = new THREE.Vector3().setFromMatrixPosition(s[0].matrixWorld);
            var q = new THREE.Vector3().setFromMatrixPosition(s[1].matrixWorld);
            return {len: p.distanceTo(q), mid: p.add(q).multiplyScalar(0.5)};
        }).sort(function (u, v) { return v.len - u.len; });
        for (var i = 0; i < pts.length && selected !== a; i++) {
            var s = pts[i].mid.project(camera);
            var x = r.left + (s.x + 1) / 2 * r.width, y = r.top + (1 - s.y) / 2 * r.height;
            if (s.z > 1 || x < r.left || x > r.right || y < r.top || y > r.bottom) continue;
            status.pick.tries++;
            status.pick.x = x;
            status.pick.y = y;
            var at = {clientX: x, clientY: y, bubbles: true};
            canvas.dispatchEvent(new PointerEvent('pointerdown', at));
            canvas.dispatchEvent(new MouseEvent('click', at));
        }
        render();
    }

    /* ---- the side panel ------------------------------------------------------------ */
    function fmt(v) {
        if (typeof v === 'number') {
            if (Number.isInteger(v)) return String(v);
            var a = Math.abs(v);
            return a !== 0 && (a < 1e-3 || a >= 1e6) ? v.toExponential(3) : String(+v.toPrecision(4));
        }
        if (Array.isArray(v)) return v.map(fmt).join(', ');
        if (v === null) return '-';
        return String(v);
    }

    function row(table, key, label, v) {
        var tr = el('tr');
        tr.setAttribute('data-key', key);
        tr.setAttribute('data-value', Array.isArray(v) ? JSON.stringify(v) : String(v));
        tr.appendChild(el('th', '', label));
        tr.appendChild(el('td', '', fmt(v)));
        table.appendChild(tr);
    }

    /* a titled table of an object's members; nested objects as tables of their own */
    function section(title, obj, prefix) {
        var nested = [];
        var table = el('table');
        Object.keys(obj).forEach(function (k) {
            var v = obj[k];
            if (v !== null && typeof v === 'object' && !Array.isArray(v)) nested.push(k);
            else if (!Array.isArray(v) || v.length <= 8) row(table, prefix + k, k.replace(/_/g, ' '), v);
        });
        if (table.childNodes.length) {
            if (title) panel.appendChild(el('h4', '', title));
            panel.appendChild(table);
        }
        nested.forEach(function (k) {
            section(k.replace(/_/g, ' '), obj[k], prefix + k + '.');
        });
    }

    function showAgent(a) {
        panel.textContent = '';
        panel.setAttribute('data-agent', a.name);
        var h = el('h3');
        var sw = el('span', 'g3-swatch');
        sw.style.background = a.colour;
        h.appendChild(sw);
        h.appendChild(document.createTextNode(a.name));
        panel.appendChild(h);
        section('', a.info, '');
    }

    function pick(obj, path) {
        return path.split('.').reduce(function (o, k) {
            return o && o[k] !== undefined ? o[k] : undefined;
        }, obj);
    }

    function showCrowd() {
        panel.textContent = '';
        panel.setAttribute('data-agent', '');
        panel.appendChild(el('h3', '', 'Crowd'));
        var table = el('table');
        [['agent_count', 'agents'], ['frames', 'frames'], ['fps', 'fps'],
         ['placement.layout', 'layout'], ['placement.spacing_used_m', 'spacing m'],
         ['sampling.seed', 'seed'], ['sampling.tau', 'temperature tau'],
         ['sampling.mean_accept', 'mean acceptance'], ['variety.spread_mean_deg', 'spread deg'],
         ['variety.agents_drifted', 'agents drifted'], ['quality.jitter.ratio', 'jitter ratio'],
         ['quality.skate.ratio', 'skate ratio'], ['quality.nearest.mean_cm', 'nearest pose cm'],
         ['quality.pairwise.mean_cm', 'pairwise cm'], ['quality.coverage.percent', 'coverage %']
        ].forEach(function (p) {
            var v = pick(crowd, p[0]);
            if (v !== undefined) row(table, p[0], p[1], v);
        });
        panel.appendChild(table);
        panel.appendChild(el('p', 'g3-hint', 'Click an agent, or choose one in the list, ' +
                                             'to see its seed, chain diagnostics and quality.'));
    }

    function fillList() {
        listEl.appendChild(el('option', '', 'crowd (' + agents.length + ' agents)'));
        agents.forEach(function (a) { listEl.appendChild(el('option', '', a.name)); });
    }

}());
