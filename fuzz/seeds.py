#!/usr/bin/env python3
"""Writes the hand-made seed inputs of every fuzz target into fuzz/corpus/<target>/.

Each seed is a small valid input (plus a few near misses), so that libFuzzer starts from
the formats' real shapes instead of discovering PNG, protobuf or JSON from nothing. The
input layouts are the ones the bodies read (see fuzz/README.md). Standard library only;
the JPEGs are the ones the project's own tests use (crates/sgnav-core/src/perception/rgb.rs).
Run from anywhere: python3 fuzz/seeds.py
"""

import base64
import json
import math
import re
import struct
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parent
REPO = ROOT.parent


def write(target, name, data):
    d = ROOT / "corpus" / target
    d.mkdir(parents=True, exist_ok=True)
    (d / f"seed-{name}").write_bytes(data if isinstance(data, bytes) else data.encode())


def png(width, height, bit_depth, color_type, raw_rows):
    def chunk(kind, body):
        c = struct.pack(">I", len(body)) + kind + body
        return c + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, color_type, 0, 0, 0)
    scan = b"".join(b"\x00" + row for row in raw_rows)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(scan))
            + chunk(b"IEND", b""))


def depth_mm(w, h):
    return [(500 + 250 * i) if i % 5 else 0 for i in range(w * h)]


def jpegs():
    text = (REPO / "crates/sgnav-core/src/perception/rgb.rs").read_text()
    out = {}
    for name in ("RED_BLUE_JPEG", "GRAY_JPEG"):
        body = re.search(name + r": &\[&str\] = &\[(.*?)\];", text, re.S).group(1)
        out[name] = base64.b64decode("".join(re.findall(r'"([^"]*)"', body)))
    return out


# depth: [selector, w-1, h-1, payload]; selector % 3: png16_mm, u16_mm, f32_m;
# bit 7: base64 cross-check; bit 6: payload sent as base64 text.
W, H = 4, 3
mm = depth_mm(W, H)
u16 = b"".join(struct.pack("<H", v) for v in mm)
f32 = b"".join(struct.pack("<f", v / 1000) for v in mm[:-3]) + struct.pack(
    "<fff", math.nan, math.inf, -1.0)
png16 = png(W, H, 16, 0, [b"".join(struct.pack(">H", v) for v in mm[r * W:(r + 1) * W])
                          for r in range(H)])
write("depth", "u16", bytes([1, W - 1, H - 1]) + u16)
write("depth", "u16-b64", bytes([0x81, W - 1, H - 1]) + u16)
write("depth", "u16-text", bytes([0x41, W - 1, H - 1]) + base64.b64encode(u16))
write("depth", "f32", bytes([2, W - 1, H - 1]) + f32)
write("depth", "png16", bytes([0, W - 1, H - 1]) + png16)
write("depth", "png16-b64", bytes([0xC0, W - 1, H - 1]) + base64.b64encode(png16))
write("depth", "png8-wrong-format", bytes([0, W - 1, H - 1]) + png(W, H, 8, 0, [bytes(W)] * H))
write("depth", "png16-wrong-size", bytes([0, 1, 1]) + png16)

# rgb: [selector, w-1, h-1, payload]; selector % 3: jpeg, png, rgb8.
RW, RH = 5, 4
pix = bytes((i * 7) % 256 for i in range(RW * RH * 3))
rgba = bytes((i * 5) % 256 for i in range(RW * RH * 4))
for name, data in jpegs().items():
    write("rgb", name.lower(), bytes([0, RW - 1, RH - 1]) + data)
write("rgb", "png-rgb", bytes([1, RW - 1, RH - 1]) + png(RW, RH, 8, 2, [
    pix[r * RW * 3:(r + 1) * RW * 3] for r in range(RH)]))
write("rgb", "png-rgba", bytes([0x81, RW - 1, RH - 1]) + png(RW, RH, 8, 6, [
    rgba[r * RW * 4:(r + 1) * RW * 4] for r in range(RH)]))
write("rgb", "rgb8", bytes([2, RW - 1, RH - 1]) + pix)
write("rgb", "rgb8-text", bytes([0x42, RW - 1, RH - 1]) + base64.b64encode(pix))


# rle: [height u16, width u16, counts u16...]
def rle(h, w, counts):
    return struct.pack("<HH", h, w) + b"".join(struct.pack("<H", c) for c in counts)


write("rle", "coco-3x4", rle(3, 4, [3, 2, 1, 3, 2, 1]))
write("rle", "leading-set", rle(2, 2, [0, 1, 3]))
write("rle", "empty-runs", rle(1, 4, [1, 0, 0, 1, 2]))
write("rle", "wide-7x150", rle(7, 150, [300, 64, 1, 200, 485]))
write("rle", "no-pixels", rle(0, 5, [0]))

# scene: a scene file, and ProcTHOR metadata.
scene = {"version": 1, "houses": [{
    "id": "house_0",
    "rooms": [{"id": "kitchen_0", "room_type": "kitchen",
               "floor_polygon_m": [[0, 0], [4, 0], [4, 3], [0, 3]]}],
    "walls": [{"from_m": [0, 0], "to_m": [4, 0], "height_m": 2.5, "thickness_m": 0.1,
               "doors": [{"offset_m": 1.0, "width_m": 0.9}]},
              {"from_m": [4, 0], "to_m": [4, 3], "height_m": 1.8, "thickness_m": 0.1}],
    "objects": [{"id": 1, "category": "tv", "center_m": [1, 1, 1.2],
                 "half_extents_m": [0.5, 0.05, 0.3], "yaw_rad": 0.5}]}]}
write("scene", "scene", json.dumps(scene, indent=1))


def box(lo, hi):
    # Unity order (x, y up, z); eight corners.
    return {"cornerPoints": [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                             for z in (lo[2], hi[2])]}


room = [
    {"objectType": "Floor", "axisAlignedBoundingBox": box([0, -0.1, 0], [3, 0, 3])},
    {"objectType": "DiningTable", "axisAlignedBoundingBox": box([1, 0, 1], [2, 0.8, 1.6]),
     "objectOrientedBoundingBox": box([1, 0, 1], [2, 0.8, 1.6])},
    {"objectType": "StoveBurner", "axisAlignedBoundingBox": box([0.2, 0.9, 0.2], [0.4, 0.95, 0.4])},
    {"objectType": "TVStand", "axisAlignedBoundingBox": box([2.5, 0, 0.1], [2.9, 0.5, 0.9])},
]
write("scene", "procthor", json.dumps({"kitchens": [room], "living_rooms": [], "bedrooms": [],
                                       "bathrooms": []}))

# frame_json: the HTTP body for the fuzz camera (4x3).
mask = {"size": [3, 4], "counts": [3, 2, 1, 3, 3]}
frame = {
    "seq": 3, "timestamp_s": 1.5,
    "pose": {"position": [0.5, 0.0, 0.9], "orientation": [0.0, 0.0, 0.0, 1.0]},
    "depth": {"encoding": "u16_mm", "data": base64.b64encode(u16).decode()},
    "rgb": {"encoding": "rgb8", "data": base64.b64encode(bytes(range(36))).decode()},
    "detections": [
        {"label": " Chair ", "score": 0.9, "bbox": [0.5, 0.0, 3.5, 9.0]},
        {"label": "tv", "score": 0.6, "mask": mask},
        {"label": "dim", "score": 0.1, "bbox": [0, 0, 1, 1]},
    ],
}
write("frame_json", "full", json.dumps(frame))
write("frame_json", "png-depth", json.dumps(dict(frame, rgb=None, detections=[], depth={
    "encoding": "png16_mm", "data": base64.b64encode(png16).decode()})).replace(
    '"rgb": null, ', ""))
write("frame_json", "nan-pose", json.dumps(dict(frame, detections=[])).replace(
    "0.5, 0.0, 0.9", "NaN, 0.0, Infinity"))


# grpc_frame: the same frame as a protobuf Frame message.
def varint(n):
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        out.append(b | (0x80 if n else 0))
        if not n:
            return bytes(out)


def field(num, wire, payload):
    key = varint(num << 3 | wire)
    if wire == 0:
        return key + varint(payload)
    if wire == 1:
        return key + struct.pack("<d", payload)
    return key + varint(len(payload)) + payload


def packed_doubles(num, values):
    return field(num, 2, b"".join(struct.pack("<d", v) for v in values))


def packed_varints(num, values):
    return field(num, 2, b"".join(varint(v) for v in values))


def image(encoding, data):
    return field(1, 2, encoding.encode()) + field(2, 2, data)


pose = packed_doubles(1, [0.5, 0.0, 0.9]) + packed_doubles(2, [0.0, 0.0, 0.0, 1.0])
dets = [
    field(1, 2, b" Chair ") + field(2, 1, 0.9) + packed_doubles(3, [0.5, 0.0, 3.5, 9.0]),
    field(1, 2, b"tv") + field(2, 1, 0.6)
    + field(4, 2, packed_varints(1, [3, 4]) + packed_varints(2, mask["counts"])),
]
msg = (field(1, 0, 3) + field(2, 1, 1.5) + field(3, 2, pose) + field(4, 2, image("u16_mm", u16))
       + field(5, 2, image("rgb8", bytes(range(36)))) + b"".join(field(6, 2, d) for d in dets))
write("grpc_frame", "full", msg)
write("grpc_frame", "png-depth", field(1, 0, 1) + field(2, 1, 0.25) + field(3, 2, pose)
      + field(4, 2, image("png16_mm", png16)))

# llm_reply: replies as models write them.
replies = {
    "edge-schema": '{"relationships": ["next to", "on"]}',
    "edge-paper": '[{"relationships": "Under"}, {"relationship": "none"}]',
    "fenced": 'Sure!\n```json\n{"distance": "2.5 m", "reason": "sofas face tvs",}\n```\n',
    "question": 'Q: {"question": "Is there a tv stand near the sofa?"} done',
    "answer": '{"answer": "Yes, a tv stand.\\u0007"}',
    "room": '{"room": "BEDROOM", "confidence": 1.7}',
    "nested": 'x {"a": [1, {"b": "}"}], "relationships": [null, "ON", "near"],} y',
}
for name, text in replies.items():
    write("llm_reply", name, text)
