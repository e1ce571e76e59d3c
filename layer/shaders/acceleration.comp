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
layout(push_constant) uniform Push {
  uint64_t src;     // the first index
  uint64_t dst;     // u32 per primitive
  uint64_t stride;  // bytes between indices
  uint count;       // indices inside the application's buffer
  uint size;        // bytes per index: 1, 2 or 4
} pc;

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
layout(push_constant) uniform Push {
  uint64_t src;              // instances, or pointers to them
  uint64_t driverInstances;  // 64 bytes each, what the driver builds from
  uint64_t records;          // OMMX_REG_INSTANCE_BYTES each
  uint64_t registry;
  uint count;                // the build's primitiveCount
  uint arrayOfPointers;
  uint slot;
  uint available;            // instances of an array inside the application's buffer
} pc;

uint64_t load64(uint64_t addr) { return uint64_t(loadWord(addr)) | (uint64_t(loadWord(addr + 4ul)) << 32u); }
void store64(uint64_t addr, uint64_t v) {
  storeWord(addr, uint(v));
  storeWord(addr + 4ul, uint(v >> 32u));
}

// The registry entry of the BLAS at `blas`, or 0 (a BLAS the layer has no
// entry for: created before the device's registry, or destroyed).
uint64_t findBlasEntry(uint64_t blas) {
  if (blas == 0ul) return 0ul;
  const uint capacity = loadWord(pc.registry + 4u * OMMX_REG_W_BLAS_CAPACITY);
  const uint maxProbe = min(loadWord(pc.registry + 4u * OMMX_REG_W_MAX_PROBE), capacity);
  const uint64_t entries = pc.registry + loadWord(pc.registry + 4u * OMMX_REG_W_BLAS_OFFSET);
  const uint lo = uint(blas), hi = uint(blas >> 32u);
  const uint start = OMMX_REG_BLAS_HASH(lo, hi) & (capacity - 1u);
  for (uint k = 0u; k < maxProbe; ++k) {
    const uint64_t entry = entries + uint64_t((start + k) & (capacity - 1u)) * OMMX_REG_BLAS_BYTES;
    const uint64_t key = load64(entry + OMMX_REG_B_KEY);
    if (key == blas) return entry;
    if (key == uint64_t(OMMX_REG_KEY_EMPTY)) break;
  }
  return 0ul;
}

void main() {
  const uint64_t slotEntry = pc.registry + loadWord(pc.registry + 4u * OMMX_REG_W_SLOTS_OFFSET) +
                             uint64_t(pc.slot) * OMMX_REG_SLOT_BYTES;
  if (invocationIndex() == 0u) {
    store64(slotEntry + OMMX_REG_S_INSTANCES, pc.records);
    storeWord(slotEntry + OMMX_REG_S_INSTANCE_COUNT, pc.count);
  }
  for (uint i = invocationIndex(); i < pc.count; i += invocationCount()) {
    const uint64_t dst = pc.driverInstances + 64ul * i;
    const uint64_t record = pc.records + uint64_t(OMMX_REG_INSTANCE_BYTES) * i;
    uint64_t at = 0ul;
    if (pc.arrayOfPointers != 0u)
      at = load64(pc.src + 8ul * i);
    else if (i < pc.available)
      at = pc.src + 64ul * i;
    if (at == 0ul) {
      // Past the end of the application's array: an inactive instance
      // (reference 0), which no ray can hit.
      for (uint w = 0u; w < 16u; ++w) storeWord(dst + 4u * w, 0u);
      storeWord(record + OMMX_REG_I_CUSTOM_INDEX_FLAGS, 0u);
      storeWord(record + OMMX_REG_I_LAYER_FLAGS, 0u);
      store64(record + OMMX_REG_I_BLAS, 0ul);
      continue;
    }
    for (uint w = 0u; w < 12u; ++w) storeWord(dst + 4u * w, loadWord(at + 4u * w));
    const uint customMask = loadWord(at + 48ul);  // instanceCustomIndex:24, mask:8
    const uint sbtFlags = loadWord(at + 52ul);    // sbt offset:24, flags:8
    const uint64_t blas = load64(at + 56ul);
    const uint appFlags = sbtFlags >> 24u;
    const uint64_t entry = findBlasEntry(blas);
    const bool micromaps =
        entry != 0ul && (loadWord(entry + OMMX_REG_B_FLAGS) & OMMX_REG_BLAS_HAS_MICROMAPS) != 0u;
    // The rules of ommx::SceneTables::driverInstances: the extension's two
    // flags mean nothing to the driver, and FORCE_OPAQUE would commit
    // micro-triangles the micromap drops.
    uint driverFlags = appFlags & ~(OMMX_INSTANCE_FORCE_2_STATE | OMMX_INSTANCE_DISABLE_OPACITY_MICROMAPS);
    if (micromaps) driverFlags &= ~OMMX_INSTANCE_FORCE_OPAQUE;
    storeWord(dst + 48ul, (customMask & 0xFF000000u) | pc.slot);
    storeWord(dst + 52ul, (sbtFlags & 0x00FFFFFFu) | (driverFlags << 24u));
    store64(dst + 56ul, blas);
    storeWord(record + OMMX_REG_I_CUSTOM_INDEX_FLAGS, (customMask & 0x00FFFFFFu) | (appFlags << 24u));
    storeWord(record + OMMX_REG_I_LAYER_FLAGS, micromaps ? OMMX_REG_INSTANCE_HAS_MICROMAPS : 0u);
    store64(record + OMMX_REG_I_BLAS, entry);
  }
}
#endif
