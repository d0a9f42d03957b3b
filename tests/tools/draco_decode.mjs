// Decode every KHR_draco_mesh_compression primitive of a .glb with Google's draco3d
// decoder (npm package draco3d) and write the same asset with plain accessors, so any
// glTF consumer can load it. The decoded attributes take the component type their
// accessor declares; triangles become uint32 indices.
// Usage: node draco_decode.mjs NODE_MODULES IN.glb OUT.glb
// Prints a JSON summary: {"primitives": N, "vertices": N, "triangles": N}.
import fs from "node:fs";
import path from "node:path";
import { createRequire } from "node:module";

const [modulesDir, input, output] = process.argv.slice(2);
const require = createRequire(path.join(path.resolve(modulesDir), "noop.js"));
const draco3d = require("draco3d");
const draco = await draco3d.createDecoderModule({});

const bytes = new Uint8Array(fs.readFileSync(input));
const view = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
const jsonLength = view.getUint32(12, true);
const doc = JSON.parse(new TextDecoder().decode(bytes.subarray(20, 20 + jsonLength)));
const binStart = 20 + jsonLength + 8;
const binLength = view.getUint32(20 + jsonLength, true);
const bin = bytes.subarray(binStart, binStart + binLength);

const pieces = [bin];
let length = bin.length;
function append(data) {  // a new 4-byte aligned bufferView of buffer 0
  const pad = (4 - (length % 4)) % 4;
  if (pad) { pieces.push(new Uint8Array(pad)); length += pad; }
  doc.bufferViews.push({ buffer: 0, byteOffset: length, byteLength: data.byteLength });
  pieces.push(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  length += data.byteLength;
  return doc.bufferViews.length - 1;
}

const TYPES = {
  5120: [draco.DT_INT8, Int8Array], 5121: [draco.DT_UINT8, Uint8Array],
  5122: [draco.DT_INT16, Int16Array], 5123: [draco.DT_UINT16, Uint16Array],
  5125: [draco.DT_UINT32, Uint32Array], 5126: [draco.DT_FLOAT32, Float32Array],
};
const WIDTH = { SCALAR: 1, VEC2: 2, VEC3: 3, VEC4: 4 };

const summary = { primitives: 0, vertices: 0, triangles: 0 };
const decoder = new draco.Decoder();
for (const mesh of doc.meshes ?? []) {
  for (const prim of mesh.primitives) {
    const ext = prim.extensions?.KHR_draco_mesh_compression;
    if (!ext) continue;
    const bv = doc.bufferViews[ext.bufferView];
    const data = bin.subarray(bv.byteOffset ?? 0, (bv.byteOffset ?? 0) + bv.byteLength);
    const buffer = new draco.DecoderBuffer();
    buffer.Init(new Int8Array(data.buffer, data.byteOffset, data.byteLength), data.byteLength);
    const geometry = new draco.Mesh();
    const status = decoder.DecodeBufferToMesh(buffer, geometry);
    draco.destroy(buffer);
    if (!status.ok() || geometry.ptr === 0) throw new Error("decode failed: " + status.error_msg());
    const points = geometry.num_points();
    for (const [name, uid] of Object.entries(ext.attributes)) {
      const accessor = doc.accessors[prim.attributes[name]];
      const [dracoType, Array_] = TYPES[accessor.componentType];
      const attribute = decoder.GetAttributeByUniqueId(geometry, uid);
      if (!attribute || attribute.ptr === 0) throw new Error(`no Draco attribute ${uid} (${name})`);
      const width = WIDTH[accessor.type];
      if (attribute.num_components() !== width) throw new Error(`${name}: ${attribute.num_components()} components`);
      const count = points * width;
      const byteLength = count * Array_.BYTES_PER_ELEMENT;
      const ptr = draco._malloc(byteLength);
      decoder.GetAttributeDataArrayForAllPoints(geometry, attribute, dracoType, byteLength, ptr);
      const values = new Array_(draco.HEAPF32.buffer, ptr, count).slice();
      draco._free(ptr);
      if (accessor.count !== points) throw new Error(`${name}: ${points} points, accessor says ${accessor.count}`);
      accessor.bufferView = append(values);
    }
    const faces = geometry.num_faces();
    const indexBytes = faces * 3 * 4;
    const ptr = draco._malloc(indexBytes);
    decoder.GetTrianglesUInt32Array(geometry, indexBytes, ptr);
    const indices = new Uint32Array(draco.HEAPF32.buffer, ptr, faces * 3).slice();
    draco._free(ptr);
    const indexAccessor = doc.accessors[prim.indices];
    indexAccessor.componentType = 5125;
    indexAccessor.count = faces * 3;
    indexAccessor.bufferView = append(indices);
    delete prim.extensions.KHR_draco_mesh_compression;
    if (!Object.keys(prim.extensions).length) delete prim.extensions;
    draco.destroy(geometry);
    summary.primitives += 1; summary.vertices += points; summary.triangles += faces;
  }
}
draco.destroy(decoder);
for (const key of ["extensionsUsed", "extensionsRequired"]) {
  if (!doc[key]) continue;
  doc[key] = doc[key].filter((e) => e !== "KHR_draco_mesh_compression");
  if (!doc[key].length) delete doc[key];
}
const padBin = (4 - (length % 4)) % 4;
if (padBin) { pieces.push(new Uint8Array(padBin)); length += padBin; }
doc.buffers[0].byteLength = length;
let json = new TextEncoder().encode(JSON.stringify(doc));
const padded = new Uint8Array(Math.ceil(json.length / 4) * 4).fill(0x20);
padded.set(json);
json = padded;
const out = new Uint8Array(12 + 8 + json.length + 8 + length);
const outView = new DataView(out.buffer);
outView.setUint32(0, 0x46546c67, true);
outView.setUint32(4, 2, true);
outView.setUint32(8, out.length, true);
outView.setUint32(12, json.length, true);
outView.setUint32(16, 0x4e4f534a, true);
out.set(json, 20);
outView.setUint32(20 + json.length, length, true);
outView.setUint32(24 + json.length, 0x004e4942, true);
let at = 28 + json.length;
for (const piece of pieces) { out.set(piece, at); at += piece.length; }
fs.writeFileSync(output, out);
console.log(JSON.stringify(summary));
