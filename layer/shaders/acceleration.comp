#version 460
#extension GL_GOOGLE_include_directive : require
// What acceleration-structure builds leave for lowered shaders
// (ommx/registry_layout.h):
//   PASS 0  a BLAS geometry's micromap indices, copied from the
//           application's index buffer (any stride, 1/2/4-byte indices) to
//           one u32 a primitive: the buffer may be rewritten or freed after
//           the build, and the lookup then needs no stride or width.
//   PASS 1  the TLAS prep: the application's instances (array or array of
//           pointers) become the driver's, each with the TLAS's slot as its
//           custom index and without the flags the driver must not see, and
//           an instance record each holds what the application gave.
#include "common.glsl"
#include "ommx/registry_layout.h"

layout(local_size_x = 64) in;

#if PASS == 0
OMMX_PUSH_BLOCK(OMMX_PUSH_INDEX_COPY);

void main() {
  for (uint i = invocationIndex(); i < pc.count; i += invocationCount()) {
    const uint64_t at = pc.src + uint64_t(i) * pc.stride;
    uint v;
    if (pc.size == 4u && (at & 3ul) == 0ul)
      v = loadWord(at);
    else {
      v = 0u;
      for (uint k = 0u; k < pc.size; ++k) v |= loadByte(at + k) << (8u * k);
    }
    storeWord(pc.dst + 4ul * i, v);
  }
}

#elif PASS == 1
OMMX_PUSH_BLOCK(OMMX_PUSH_INSTANCE_PREP);

// Instances, instance records and registry entries are 16-aligned (the
// spec's alignment for instance data; the layer's own layouts): moved as
// uvec4 (field positions checked in acceleration_structures.cpp), four loads
// an instance instead of sixteen, which is what the prep
// costs on drivers where each device-address access is expensive.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer Quads { uvec4 q[]; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer Pairs { uvec2 p[]; };

uint64_t load64(uint64_t addr) {
  const uvec2 v = Pairs(addr).p[0];
  return uint64_t(v.x) | (uint64_t(v.y) << 32u);
}

// The registry entry of the BLAS at `blas`, or 0 (a BLAS the layer has no
// entry for: created before the device's registry, or destroyed).
uint64_t findBlasEntry(uint64_t blas, uint capacity, uint maxProbe, uint64_t entries) {
  if (blas == 0ul) return 0ul;
  const uint lo = uint(blas), hi = uint(blas >> 32u);
  const uint start = OMMX_REG_BLAS_HASH(lo, hi) & (capacity - 1u);
  for (uint k = 0u; k < maxProbe; ++k) {
    const uint64_t entry = entries + uint64_t((start + k) & (capacity - 1u)) * OMMX_REG_BLAS_BYTES;
    const uvec2 key = Pairs(entry + OMMX_REG_B_KEY).p[0];
    if (key == uvec2(lo, hi)) return entry;
    if (key == uvec2(OMMX_REG_KEY_EMPTY, 0u)) break;
  }
  return 0ul;
}

void main() {
  const uvec4 header0 = Quads(pc.registry).q[0];  // magic, version, slots, BLAS capacity
  const uvec4 header1 = Quads(pc.registry).q[1];  // slots offset, BLAS offset, max probe
  const uint capacity = header0.w;
  const uint maxProbe = min(header1.z, capacity);
  const uint64_t entries = pc.registry + header1.y;
  if (invocationIndex() == 0u) {
    const uint64_t slotEntry = pc.registry + header1.x + uint64_t(pc.slot) * OMMX_REG_SLOT_BYTES;
    Quads(slotEntry).q[0] = uvec4(uint(pc.records), uint(pc.records >> 32u), pc.count, 0u);
  }
  for (uint i = invocationIndex(); i < pc.count; i += invocationCount()) {
    Quads dst = Quads(pc.driverInstances + 64ul * i);
    Quads record = Quads(pc.records + uint64_t(OMMX_REG_INSTANCE_BYTES) * i);
    uint64_t at = 0ul;
    if (pc.arrayOfPointers != 0u)
      at = load64(pc.src + 8ul * i);
    else if (i < pc.available)
      at = pc.src + 64ul * i;
    if (at == 0ul) {
      // Past the end of the application's array: an inactive instance
      // (reference 0), which no ray can hit.
      for (uint w = 0u; w < 4u; ++w) dst.q[w] = uvec4(0u);
      record.q[0] = uvec4(0u);
      continue;
    }
    Quads src = Quads(at);
    const uvec4 last = src.q[3];  // customIndex:24 mask:8, sbt offset:24 flags:8, BLAS address
    const uint appFlags = last.y >> 24u;
    const uint64_t entry = findBlasEntry(uint64_t(last.z) | (uint64_t(last.w) << 32u), capacity,
                                         maxProbe, entries);
    const bool micromaps =
        entry != 0ul && (loadWord(entry + OMMX_REG_B_FLAGS) & OMMX_REG_BLAS_HAS_MICROMAPS) != 0u;
    // The rules of ommx::SceneTables::driverInstances: the extension's two
    // flags mean nothing to the driver, and FORCE_OPAQUE would commit
    // micro-triangles the micromap drops.
    uint driverFlags = appFlags & ~(OMMX_INSTANCE_FORCE_2_STATE | OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS);
    if (micromaps) driverFlags &= ~OMMX_INSTANCE_FORCE_OPAQUE;
    dst.q[0] = src.q[0];
    dst.q[1] = src.q[1];
    dst.q[2] = src.q[2];
    dst.q[3] = uvec4((last.x & 0xFF000000u) | pc.slot, (last.y & 0x00FFFFFFu) | (driverFlags << 24u),
                     last.z, last.w);
    record.q[0] = uvec4((last.x & 0x00FFFFFFu) | (appFlags << 24u),
                        micromaps ? OMMX_REG_INSTANCE_HAS_MICROMAPS : 0u, uint(entry),
                        uint(entry >> 32u));
  }
}
#endif
