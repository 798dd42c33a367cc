// SPDX-License-Identifier: Apache-2.0
// The 3D view of a ctfix report page (report.html): three.js (Debian's libjs-three, r111, and its
// OrbitControls), embedded in the page together with this file and the data it draws. LPS mm.
// Contract with tests/report/check_report_html.py: the canvas #ctfix-viewer; window.ctfixViewer
// = {ready, frames, objects} once a frame is drawn; one checkbox input[data-object=NAME] per object.
(function () {
    'use strict';
    const data = JSON.parse(document.getElementById('ctfix-data').textContent);
    const canvas = document.getElementById('ctfix-viewer');
    const state = { ready: false, frames: 0, objects: [] };
    window.ctfixViewer = state;
    if (!canvas || !data.viewer) return;

    function decode(text, Type) {
        const bin = atob(text);
        const bytes = new Uint8Array(bin.length);
        for (let i = 0; i < bin.length; ++i) bytes[i] = bin.charCodeAt(i);
        return new Type(bytes.buffer);
    }
    function colour(rgb) { return new THREE.Color(rgb[0], rgb[1], rgb[2]); }
    function vec(a) { return new THREE.Vector3(a[0], a[1], a[2]); }

    let renderer;
    try {
        renderer = new THREE.WebGLRenderer({ canvas: canvas, antialias: true, preserveDrawingBuffer: true });
    } catch (e) {
        document.getElementById('ctfix-viewer-note').textContent =
            'This browser cannot show the 3D view (no WebGL): ' + e.message;
        return;
    }
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setClearColor(0xffffff, 1);
    const scene = new THREE.Scene();
    const groups = {};
    function group(name) {
        if (!groups[name]) {
            groups[name] = new THREE.Group();
            scene.add(groups[name]);
            state.objects.push(name);
        }
        return groups[name];
    }

    // Meshes: positions as float32 xyz, triangles as uint32 indices (little-endian, base64).
    for (const m of data.meshes) {
        const geometry = new THREE.BufferGeometry();
        geometry.setAttribute('position', new THREE.BufferAttribute(decode(m.positions, Float32Array), 3));
        geometry.setIndex(new THREE.BufferAttribute(decode(m.indices, Uint32Array), 1));
        geometry.computeVertexNormals();
        const translucent = m.opacity < 1;
        const material = new THREE.MeshLambertMaterial({
            color: colour(m.colour), side: THREE.DoubleSide, transparent: translucent,
            opacity: m.opacity, depthWrite: !translucent,
            // Surfaces drawn on the bone (R, the fixture's bottom) win over the bone's own surface.
            polygonOffset: m.onTop === true, polygonOffsetFactor: -1, polygonOffsetUnits: -4
        });
        const mesh = new THREE.Mesh(geometry, material);
        mesh.renderOrder = translucent ? 2 : 0;
        group(m.name).add(mesh);
    }
    // Cutting planes: squares through their point, normal to their normal.
    for (const p of data.planes) {
        const geometry = new THREE.PlaneBufferGeometry(p.size, p.size);
        const material = new THREE.MeshBasicMaterial({
            color: colour(p.colour), side: THREE.DoubleSide, transparent: true, opacity: 0.35, depthWrite: false
        });
        const mesh = new THREE.Mesh(geometry, material);
        mesh.quaternion.setFromUnitVectors(new THREE.Vector3(0, 0, 1), vec(p.normal).normalize());
        mesh.position.copy(vec(p.point));
        mesh.renderOrder = 3;
        group('planes').add(mesh);
    }
    // Picks: small spheres, the given point and where it was snapped to.
    for (const k of data.markers) {
        const mesh = new THREE.Mesh(new THREE.SphereBufferGeometry(k.radius, 20, 14),
                                    new THREE.MeshLambertMaterial({ color: colour(k.colour) }));
        mesh.position.copy(vec(k.point));
        group('picks').add(mesh);
    }

    scene.add(new THREE.AmbientLight(0xffffff, 0.45));
    const camera = new THREE.OrthographicCamera(-1, 1, 1, -1, -1e5, 1e5);
    const headlight = new THREE.DirectionalLight(0xffffff, 0.65);
    headlight.position.set(0.3, 0.4, 1);
    camera.add(headlight);
    scene.add(camera);

    const view = data.view;
    const centre = vec(view.centre);
    const halfHeight = view.halfHeight;
    function frame() {
        const w = canvas.clientWidth, h = canvas.clientHeight;
        renderer.setSize(w, h, false);
        const aspect = w / Math.max(h, 1);
        camera.left = -halfHeight * aspect;
        camera.right = halfHeight * aspect;
        camera.top = halfHeight;
        camera.bottom = -halfHeight;
        camera.updateProjectionMatrix();
    }
    function home() {
        camera.up.copy(vec(view.up));
        camera.position.copy(centre.clone().sub(vec(view.direction).normalize().multiplyScalar(4 * halfHeight)));
        camera.zoom = 1;
        camera.lookAt(centre);
        frame();
    }
    home();
    const controls = new THREE.OrbitControls(camera, canvas);
    controls.target.copy(centre);
    controls.update();
    controls.saveState();

    // The scale bar (1, 2, 5 × 10^k mm, about 100 px) and the LPS axes in the corner.
    const bar = document.getElementById('ctfix-scale');
    const axes = document.getElementById('ctfix-axes');
    function drawScale() {
        const mmPerPixel = (camera.top - camera.bottom) / camera.zoom / Math.max(canvas.clientHeight, 1);
        const want = 100 * mmPerPixel;
        const step = Math.pow(10, Math.floor(Math.log10(want)));
        let mm = step;
        for (const f of [1, 2, 5, 10]) if (f * step <= want) mm = f * step;
        bar.querySelector('.bar').style.width = (mm / mmPerPixel).toFixed(1) + 'px';
        bar.querySelector('.label').textContent = (mm >= 1 ? mm.toFixed(0) : mm.toPrecision(1)) + ' mm';
    }
    function drawAxes() {
        const g = axes.getContext('2d');
        const s = axes.width, c = s / 2, r = s * 0.36;
        g.clearRect(0, 0, s, s);
        const toView = new THREE.Matrix4().extractRotation(camera.matrixWorldInverse);
        const ends = [];
        const names = [['L', 'R', '#c62828'], ['P', 'A', '#2e7d32'], ['S', 'I', '#1565c0']];
        for (let a = 0; a < 3; ++a) {
            const d = new THREE.Vector3(a === 0 ? 1 : 0, a === 1 ? 1 : 0, a === 2 ? 1 : 0).applyMatrix4(toView);
            ends.push({ d: d, plus: names[a][0], minus: names[a][1], colour: names[a][2] });
        }
        ends.sort((p, q) => p.d.z - q.d.z);
        g.font = 'bold 13px sans-serif';
        g.textAlign = 'center';
        g.textBaseline = 'middle';
        for (const e of ends) {
            g.strokeStyle = e.colour;
            g.fillStyle = e.colour;
            g.lineWidth = 2;
            g.beginPath();
            g.moveTo(c - e.d.x * r, c + e.d.y * r);
            g.lineTo(c + e.d.x * r, c - e.d.y * r);
            g.stroke();
            g.fillText(e.plus, c + e.d.x * (r + 9), c - e.d.y * (r + 9));
            g.globalAlpha = 0.5;
            g.fillText(e.minus, c - e.d.x * (r + 9), c + e.d.y * (r + 9));
            g.globalAlpha = 1;
        }
    }
    function render() {
        renderer.render(scene, camera);
        drawScale();
        drawAxes();
        state.frames += 1;
    }
    controls.addEventListener('change', render);
    window.addEventListener('resize', () => { frame(); render(); });

    for (const input of document.querySelectorAll('input[data-object]')) {
        const g = groups[input.dataset.object];
        if (!g) { input.disabled = true; continue; }
        g.visible = input.checked;
        input.addEventListener('change', () => { g.visible = input.checked; render(); });
    }
    const reset = document.getElementById('ctfix-home');
    if (reset) reset.addEventListener('click', () => { controls.reset(); render(); });

    render();
    state.ready = true;
})();
