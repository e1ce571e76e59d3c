#!/usr/bin/env python3
"""Writes the small glTF assets the glTF fuzzer starts from (and the tests
load): a 2x2-quad grid with an 8x8 alpha-disc texture and alphaMode MASK, as
.gltf with data URIs (with a sampler) and as .glb (image in a bufferView, no
sampler). Run from this folder; ommx-bake makes baked.glb from leaf.glb."""
import base64, json, math, struct, zlib

def png(n):
    rows = b""
    for y in range(n):
        rows += b"\0"
        for x in range(n):
            r = math.hypot((x + 0.5) / n - 0.5, (y + 0.5) / n - 0.5)
            a = int(max(0.0, min(1.0, 0.5 + (0.35 - r) * 8)) * 255)
            rows += bytes([30, 160, 40, a])
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", n, n, 8, 6, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b""))

q = 2
pos, uv, idx = [], [], []
for j in range(q + 1):
    for i in range(q + 1):
        pos += [i / q, j / q, 0.0]
        uv += [i / q, j / q]
for j in range(q):
    for i in range(q):
        a = j * (q + 1) + i
        b, c = a + 1, a + q + 1
        idx += [a, b, c, b, c + 1, c]
geometry = struct.pack(f"<{len(pos)}f", *pos) + struct.pack(f"<{len(uv)}f", *uv) + struct.pack(f"<{len(idx)}H", *idx)
while len(geometry) % 4:
    geometry += b"\0"
P, U, I = 4 * len(pos), 4 * len(uv), 2 * len(idx)
image = png(8)

def doc(buffer, views, img, sampler):
    d = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "buffers": [buffer], "bufferViews": views,
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(pos) // 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": len(uv) // 2, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": len(idx), "type": "SCALAR"}],
        "images": [img], "textures": [{"source": 0}],
        "materials": [{"alphaMode": "MASK", "alphaCutoff": 0.5,
                       "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1}, "indices": 2,
                                    "material": 0}]}]}
    if sampler:
        d["samplers"] = [{"magFilter": 9728, "wrapS": 33071, "wrapT": 33648}]
        d["textures"][0]["sampler"] = 0
    return d

views = [{"buffer": 0, "byteOffset": 0, "byteLength": P},
         {"buffer": 0, "byteOffset": P, "byteLength": U},
         {"buffer": 0, "byteOffset": P + U, "byteLength": I}]
uri = "data:application/octet-stream;base64," + base64.b64encode(geometry).decode()
d = doc({"byteLength": len(geometry), "uri": uri}, views,
        {"uri": "data:image/png;base64," + base64.b64encode(image).decode()}, True)
open("leaf_datauri.gltf", "w").write(json.dumps(d, indent=1))

binary = geometry + image
while len(binary) % 4:
    binary += b"\0"
d = doc({"byteLength": len(binary)}, views + [{"buffer": 0, "byteOffset": len(geometry), "byteLength": len(image)}],
        {"bufferView": 3, "mimeType": "image/png"}, False)
text = json.dumps(d).encode()
while len(text) % 4:
    text += b" "
glb = (struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + len(binary))
       + struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(binary), b"BIN\0") + binary)
open("leaf.glb", "wb").write(glb)
