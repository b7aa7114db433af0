// Screenshot of a baked.glb as three.js shows it from the file's first
// camera, in headless Chromium (SwiftShader WebGL), driven by puppeteer-core.
//
// Usage: node tests/threejs_shot.mjs BAKED.glb OUT.png WIDTH HEIGHT
// Environment: THREE_NODE_MODULES (a node_modules folder holding `three` and
// `puppeteer-core`, from npm), CHROMIUM (the browser; default: chromium).
// Prints one JSON line: the camera's near and far planes as three.js set them.
import { createServer } from 'node:http';
import { readFileSync, writeFileSync } from 'node:fs';
import { join, normalize, resolve } from 'node:path';
import { createRequire } from 'node:module';

const [glb, out, w, h] = process.argv.slice(2);
const modules = resolve(process.env.THREE_NODE_MODULES || 'target/node/node_modules');
const require = createRequire(join(modules, 'noop.js'));
const puppeteer = require('puppeteer-core');
const [width, height] = [Number(w), Number(h)];

const page = `<!doctype html><html><body style="margin:0;background:#000">
<script type="importmap">{"imports":{"three":"/three/build/three.module.js","three/addons/":"/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
renderer.setPixelRatio(1);
renderer.setSize(${width}, ${height});
renderer.setClearColor(0x000000, 1);
document.body.appendChild(renderer.domElement);
new GLTFLoader().load('/scene.glb', (gltf) => {
  const camera = gltf.cameras[0];
  camera.aspect = ${width} / ${height};
  camera.updateProjectionMatrix();
  renderer.render(gltf.scene, camera);
  window.result = { png: renderer.domElement.toDataURL('image/png'), near: camera.near, far: camera.far };
}, undefined, (e) => { window.result = { error: String(e) }; });
</script></body></html>`;

const server = createServer((req, res) => {
  const url = decodeURIComponent(req.url.split('?')[0]);
  try {
    if (url === '/') {
      res.writeHead(200, { 'content-type': 'text/html' });
      res.end(page);
    } else if (url === '/scene.glb') {
      res.writeHead(200, { 'content-type': 'model/gltf-binary' });
      res.end(readFileSync(glb));
    } else if (url.startsWith('/three/')) {
      const file = normalize(join(modules, 'three', url.slice('/three/'.length)));
      res.writeHead(200, { 'content-type': 'text/javascript' });
      res.end(readFileSync(file));
    } else {
      res.writeHead(404);
      res.end();
    }
  } catch (e) {
    res.writeHead(404);
    res.end(String(e));
  }
});
await new Promise((ok) => server.listen(0, '127.0.0.1', ok));
const browser = await puppeteer.launch({
  executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
  headless: true,
  args: ['--no-sandbox', '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist'],
});
try {
  const tab = await browser.newPage();
  await tab.setViewport({ width, height, deviceScaleFactor: 1 });
  await tab.goto(`http://127.0.0.1:${server.address().port}/`);
  await tab.waitForFunction('window.result !== undefined', { timeout: 120000 });
  const r = await tab.evaluate('window.result');
  if (r.error) throw new Error(r.error);
  writeFileSync(out, Buffer.from(r.png.split(',')[1], 'base64'));
  console.log(JSON.stringify({ near: r.near, far: r.far }));
} finally {
  await browser.close();
  server.close();
}
