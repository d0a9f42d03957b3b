// Pose a .glb with three.js (GLTFLoader + AnimationMixer) and write the world position
// of every mesh vertex at each requested (animation, time).
// Usage: node three_pose.mjs NODE_MODULES IN.glb OUT.bin SPEC.json
// SPEC.json: {"poses": [{"animation": INDEX, "time": SECONDS}, ...]} (INDEX = the glTF
// animation's index; the loader keeps the file's order in gltf.animations).
// OUT.bin: uint32 header length, a JSON header {vertex_count, pose_count, animations
// (the loaded clips' names), meshes}, then
// float64 positions (1 + pose_count, vertex_count, 3): the rest pose (no action) first.
// Meshes are taken in scene traversal order; each one's vertices in attribute order.
// Images are not decodable here (no DOM), so images, textures and samplers are removed
// from the document before parsing: only geometry and animation are compared.
import fs from "node:fs";
import path from "node:path";
import { pathToFileURL } from "node:url";

const [modulesDir, input, output, specPath] = process.argv.slice(2);
const three = await import(pathToFileURL(path.join(modulesDir, "three/build/three.module.js")).href);
const { GLTFLoader } = await import(
  pathToFileURL(path.join(modulesDir, "three/examples/jsm/loaders/GLTFLoader.js")).href);
// three.js's own meshoptimizer decoder (WebAssembly, no workers), for EXT_meshopt_compression.
const { MeshoptDecoder } = await import(
  pathToFileURL(path.join(modulesDir, "three/examples/jsm/libs/meshopt_decoder.module.js")).href);
await MeshoptDecoder.ready;

function withoutImages(bytes) {
  // Rebuild the GLB with a JSON chunk that no longer references images.
  const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  const jsonLength = view.getUint32(12, true);
  const doc = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
  delete doc.images;
  delete doc.textures;
  delete doc.samplers;
  for (const material of doc.materials ?? []) {
    const pbr = material.pbrMetallicRoughness ?? {};
    delete pbr.baseColorTexture;
    delete pbr.metallicRoughnessTexture;
    delete material.normalTexture;
    delete material.occlusionTexture;
    delete material.emissiveTexture;
    delete material.extensions;
  }
  let json = new TextEncoder().encode(JSON.stringify(doc));
  const padded = new Uint8Array(Math.ceil(json.length / 4) * 4).fill(0x20);
  padded.set(json);
  json = padded;
  const rest = bytes.subarray(20 + jsonLength);
  const out = new Uint8Array(12 + 8 + json.length + rest.length);
  const outView = new DataView(out.buffer);
  outView.setUint32(0, 0x46546c67, true);
  outView.setUint32(4, 2, true);
  outView.setUint32(8, out.length, true);
  outView.setUint32(12, json.length, true);
  outView.setUint32(16, 0x4e4f534a, true);
  out.set(json, 20);
  out.set(rest, 20 + json.length);
  return out.buffer;
}

const spec = JSON.parse(fs.readFileSync(specPath, "utf8"));
const glb = withoutImages(new Uint8Array(fs.readFileSync(input)));
const gltf = await new Promise((resolve, reject) => new GLTFLoader().setMeshoptDecoder(MeshoptDecoder).parse(glb, "", resolve, reject));
const root = gltf.scene;

const meshes = [];
root.traverse((o) => { if (o.isMesh) meshes.push(o); });
const vertexCount = meshes.reduce((n, m) => n + m.geometry.attributes.position.count, 0);

// The loaded state is the rest pose; every pose starts from it again.
const saved = [];
root.traverse((o) => saved.push([o, o.position.clone(), o.quaternion.clone(), o.scale.clone(),
  o.morphTargetInfluences ? o.morphTargetInfluences.slice() : null]));
function restore() {
  for (const [o, p, q, s, w] of saved) {
    o.position.copy(p); o.quaternion.copy(q); o.scale.copy(s);
    if (w) o.morphTargetInfluences.splice(0, w.length, ...w);
  }
}

const poseCount = spec.poses.length;
const data = new Float64Array((1 + poseCount) * vertexCount * 3);
const v = new three.Vector3();
function capture(slot) {
  root.updateMatrixWorld(true);
  let k = slot * vertexCount * 3;
  for (const mesh of meshes) {
    // Mesh.getVertexPosition applies the morph targets with morphTargetInfluences and,
    // for a SkinnedMesh, applyBoneTransform: the CPU twin of three's vertex shader.
    if (mesh.isSkinnedMesh) mesh.skeleton.update();
    const count = mesh.geometry.attributes.position.count;
    for (let i = 0; i < count; i++) {
      mesh.getVertexPosition(i, v);
      v.applyMatrix4(mesh.matrixWorld);
      data[k++] = v.x; data[k++] = v.y; data[k++] = v.z;
    }
  }
}

capture(0);
const mixer = new three.AnimationMixer(root);
spec.poses.forEach((request, n) => {
  const clip = gltf.animations[request.animation];
  if (!clip) throw new Error(`no animation ${request.animation}`);
  mixer.stopAllAction();
  mixer.uncacheRoot(root);
  restore();
  const action = mixer.clipAction(clip);
  // Played once and held at the end, so t = duration shows the last key, not the first.
  action.setLoop(three.LoopOnce, 1);
  action.clampWhenFinished = true;
  action.play();
  mixer.setTime(request.time);
  capture(n + 1);
});

const header = new TextEncoder().encode(JSON.stringify({
  vertex_count: vertexCount, pose_count: poseCount, revision: three.REVISION,
  animations: gltf.animations.map((a) => a.name),
  meshes: meshes.map((m) => ({ name: m.name, count: m.geometry.attributes.position.count })),
}));
const head = new Uint8Array(4);
new DataView(head.buffer).setUint32(0, header.length, true);
fs.writeFileSync(output, Buffer.concat([head, header, new Uint8Array(data.buffer)]));
