// ommx registry lookup: the backend of ommx/candidate.glsl for shaders the
// ommx layer lowered. Instead of a descriptor of the application's, it reads
// the layer's per-device registry (ommx/registry_layout.h) through device
// addresses: the driver's instance custom index is a slot, the slot gives the
// TLAS's instance records, an instance record the application's custom index
// and flags and its BLAS entry, the entry the geometry records, a geometry
// record the index copy and the micromap's device image
// (ommx/micromap_layout.h).
//
// Every step is bounded by the count the previous one gives, and every
// address is a full 64-bit sum, so undefined inputs (instances the layer did
// not prepare, indices past an array, corrupt records) read inside the
// layer's buffers only. What each yields: docs/lowering.md, "Layer mode".
//
// The registry's address is two specialization constants; the lowering pass
// replaces them by the address's words (LoweringOptions::registryAddress), a
// shader using this file by hand specializes them.
#ifndef OMMX_REGISTRY_GLSL
#define OMMX_REGISTRY_GLSL
#ifdef OMMX_BACKEND_GLSL
#error "ommx/tables.glsl and ommx/registry.glsl are two backends of one lookup: include one"
#endif
#define OMMX_BACKEND_GLSL

// Addresses are uvec2 (low, high word): no 64-bit integers, so no Int64
// capability is added to the application's module.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require

#include "ommx/micromap.glsl"
#include "ommx/micromap_layout.h"
#include "ommx/registry_layout.h"

#ifndef OMMX_REGISTRY_ADDRESS_LO_SPEC_ID
#define OMMX_REGISTRY_ADDRESS_LO_SPEC_ID 1046
#endif
#ifndef OMMX_REGISTRY_ADDRESS_HI_SPEC_ID
#define OMMX_REGISTRY_ADDRESS_HI_SPEC_ID 1047
#endif
layout(constant_id = OMMX_REGISTRY_ADDRESS_LO_SPEC_ID) const uint ommxRegistryAddressLo = 0u;
layout(constant_id = OMMX_REGISTRY_ADDRESS_HI_SPEC_ID) const uint ommxRegistryAddressHi = 0u;

// Every read is at a computed address: an index into a runtime array would be
// a signed 32-bit offset. Records are read four words at a time where their
// layout allows (8-aligned, 16 bytes inside the record): half the loads of
// the chain, which on lavapipe took the layer/table time ratio from 1.17x to
// 1.12x (docs/lowering.md, "Measured").
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer OmmxRegWord {
  uint value;
};
layout(buffer_reference, std430, buffer_reference_align = 8) readonly buffer OmmxRegWords4 {
  uvec4 value;
};

// base + index * stride + offset, carried into the high word.
uvec2 ommxRegAddress(uvec2 base, uint index, uint stride, uint offset) {
  uint productHi, productLo, carry0, carry1;
  umulExtended(index, stride, productHi, productLo);
  uint lo = uaddCarry(productLo, offset, carry0);
  uint sum = uaddCarry(base.x, lo, carry1);
  return uvec2(sum, base.y + productHi + carry0 + carry1);
}

// The word at byte `offset` from `address`.
uint ommxRegLoad(uvec2 address, uint offset) {
  return OmmxRegWord(ommxRegAddress(address, 0u, 0u, offset)).value;
}

// The four words at byte `offset` (8-aligned) from `address`.
uvec4 ommxRegLoad4(uvec2 address, uint offset) {
  return OmmxRegWords4(ommxRegAddress(address, 0u, 0u, offset)).value;
}

bool ommxRegIsNull(uvec2 address) { return address.x == 0u && address.y == 0u; }

uvec2 ommxRegistryAddress() {
  // Built in a local: glslang 12 crashes on a buffer reference constructed
  // straight from a constant expression.
  uvec2 address = uvec2(ommxRegistryAddressLo, ommxRegistryAddressHi);
  return address;
}

// Fields of a record read as four words at once (ommxRegLoad4 at `base`):
// the word at byte `offset` of the record, and the 64-bit address there.
#define OMMX_REG_FIELD(words, base, offset) (words)[((offset) - (base)) / 4u]
#define OMMX_REG_ADDRESS_FIELD(words, base, offset) \
  uvec2(OMMX_REG_FIELD(words, base, offset), OMMX_REG_FIELD(words, base, (offset) + 4u))

// The instance record of a candidate (its 16 bytes), or false for an
// instance the layer did not prepare: slot 0, a slot past the registry's
// capacity, an empty slot or an instance id past the slot's count.
bool ommxRegInstanceRecord(uint driverCustomIndex, uint instanceId, out uvec4 record) {
  record = uvec4(0u);
  uvec2 registry = ommxRegistryAddress();
  if (ommxRegIsNull(registry) || driverCustomIndex == 0u) return false;
  uvec4 header = ommxRegLoad4(registry, 0u), header1 = ommxRegLoad4(registry, 16u);
  if (driverCustomIndex >= OMMX_REG_FIELD(header, 0u, OMMX_REG_W_SLOT_CAPACITY * 4u)) return false;
  uvec4 slot = ommxRegLoad4(
      ommxRegAddress(registry, driverCustomIndex, OMMX_REG_SLOT_BYTES,
                     OMMX_REG_FIELD(header1, 16u, OMMX_REG_W_SLOTS_OFFSET * 4u)),
      0u);
  uvec2 instances = OMMX_REG_ADDRESS_FIELD(slot, 0u, OMMX_REG_S_INSTANCES);
  if (ommxRegIsNull(instances) || instanceId >= OMMX_REG_FIELD(slot, 0u, OMMX_REG_S_INSTANCE_COUNT))
    return false;
  record = ommxRegLoad4(ommxRegAddress(instances, instanceId, OMMX_REG_INSTANCE_BYTES, 0u), 0u);
  return true;
}

// The micromap state at `bary` of `primitive` of the geometry record whose
// words are `g0` (bytes 0..15) and `g1` (16..31), which has
// OMMX_GEOMETRY_HAS_MICROMAP: false when nothing valid is attached to that
// triangle, which then takes the geometry's own opacity.
bool ommxRegMicromapState(uvec4 g0, uvec4 g1, uint primitive, vec2 bary, out uint state) {
  state = OMMX_STATE_TRANSPARENT;
  if (primitive >= OMMX_REG_FIELD(g0, 0u, OMMX_REG_G_PRIMITIVE_COUNT)) return false;
  uint flags = OMMX_REG_FIELD(g0, 0u, OMMX_REG_G_FLAGS);
  uint code = (flags & OMMX_GEOMETRY_INDEX_MASK) >> OMMX_GEOMETRY_INDEX_SHIFT;
  uint raw = primitive;
  if (code != OMMX_INDEX_CODE_NONE) {
    uvec2 indices = OMMX_REG_ADDRESS_FIELD(g1, 16u, OMMX_REG_G_INDICES);
    if (ommxRegIsNull(indices)) return false;
    raw = ommxRegLoad(ommxRegAddress(indices, primitive, 4u, 0u), 0u);
    // Special indices need no micromap (it may be null).
    if (ommxSpecialIndexState(raw, ommxIndexTypeOfCode(code), state)) return true;
  }
  uvec2 image = OMMX_REG_ADDRESS_FIELD(g1, 16u, OMMX_REG_G_MICROMAP);
  if (ommxRegIsNull(image)) return false;
  uint carry;
  uint triangle = uaddCarry(raw, OMMX_REG_FIELD(g0, 0u, OMMX_REG_G_BASE_TRIANGLE), carry);
  if (carry != 0u) return false;
  // Header words 0..11 (OMMX_MM_HEADER_BYTES), read as three.
  uvec4 h0 = ommxRegLoad4(image, 0u), h1 = ommxRegLoad4(image, 16u), h2 = ommxRegLoad4(image, 32u);
  if (OMMX_REG_FIELD(h0, 0u, OMMX_MM_W_MAGIC * 4u) != OMMX_MM_MAGIC ||
      (OMMX_REG_FIELD(h0, 0u, OMMX_MM_W_FLAGS * 4u) & OMMX_MM_FLAG_INVALID) != 0u ||
      triangle >= OMMX_REG_FIELD(h0, 0u, OMMX_MM_W_TRIANGLE_COUNT * 4u))
    return false;
  uvec2 triangleRecord = ommxRegAddress(image, triangle, OMMX_MM_RECORD_BYTES,
                                        OMMX_REG_FIELD(h1, 16u, OMMX_MM_W_RECORDS_OFFSET * 4u));
  uint dataOffset = ommxRegLoad(triangleRecord, OMMX_MM_R_DATA_OFFSET * 4u);
  uint levelFormat = ommxRegLoad(triangleRecord, OMMX_MM_R_LEVEL_FORMAT * 4u);
  uint level = levelFormat & 0xFFFFu;
  uint format = levelFormat >> 16u;
  // NONE (an undefined build input) or anything the layer would not write.
  if ((format != OMMX_MM_FORMAT_2_STATE && format != OMMX_MM_FORMAT_4_STATE) ||
      level > OMMX_MAX_SUBDIVISION_LEVEL)
    return false;
  uint wordIndex, bitInWord;
  ommxStateBitAddress(dataOffset, format, ommxBirdCurveIndex(bary.x, bary.y, level), wordIndex,
                      bitInWord);
  // The image's invariant keeps the states inside it; a corrupt record must
  // not make the read leave it either.
  if (wordIndex >= OMMX_REG_FIELD(h2, 32u, OMMX_MM_W_IMAGE_SIZE * 4u) / 4u) return false;
  state = ommxStateFromWord(ommxRegLoad(ommxRegAddress(image, wordIndex, 4u, 0u), 0u), bitInWord,
                            format);
  return true;
}

// ---- The backend contract of ommx/candidate.glsl ----------------------------

bool ommxCandidateSource(uint driverCustomIndex, uint instanceId, uint geometryIndex,
                         uint primitive, vec2 bary, bool triangle, bool micromapsEnabled,
                         out uint instanceFlags, out bool micromapAttached, out uint state,
                         out bool geometryOpaque) {
  instanceFlags = 0u;
  micromapAttached = false;
  state = OMMX_STATE_TRANSPARENT;
  geometryOpaque = false;
  uvec4 record;
  if (!ommxRegInstanceRecord(driverCustomIndex, instanceId, record)) return false;
  // Without micromap geometry the driver saw the application's instance and
  // geometry flags (less 0x10/0x20, which then mean nothing).
  if ((OMMX_REG_FIELD(record, 0u, OMMX_REG_I_LAYER_FLAGS) & OMMX_REG_INSTANCE_HAS_MICROMAPS) == 0u)
    return false;
  uvec2 blas = OMMX_REG_ADDRESS_FIELD(record, 0u, OMMX_REG_I_BLAS);
  if (ommxRegIsNull(blas)) return false;
  // BLAS entry bytes 8..23: geometries (u64), geometry count, flags.
  uvec4 entry = ommxRegLoad4(blas, OMMX_REG_B_GEOMETRIES);
  uvec2 geometries = OMMX_REG_ADDRESS_FIELD(entry, OMMX_REG_B_GEOMETRIES, OMMX_REG_B_GEOMETRIES);
  if (ommxRegIsNull(geometries) ||
      geometryIndex >= OMMX_REG_FIELD(entry, OMMX_REG_B_GEOMETRIES, OMMX_REG_B_GEOMETRY_COUNT))
    return false;
  instanceFlags = OMMX_REG_FIELD(record, 0u, OMMX_REG_I_CUSTOM_INDEX_FLAGS) >> 24u;
  uvec2 geometry = ommxRegAddress(geometries, geometryIndex, OMMX_REG_GEOMETRY_BYTES, 0u);
  uvec4 g0 = ommxRegLoad4(geometry, 0u);
  uint flags = OMMX_REG_FIELD(g0, 0u, OMMX_REG_G_FLAGS);
  geometryOpaque = (flags & OMMX_GEOMETRY_OPAQUE) != 0u;
  if (triangle && micromapsEnabled && (flags & OMMX_GEOMETRY_HAS_MICROMAP) != 0u)
    micromapAttached = ommxRegMicromapState(g0, ommxRegLoad4(geometry, 16u), primitive, bary, state);
  return true;
}

// The layer put the slot where the application's custom index was; the
// instance record keeps the application's. An instance the layer did not
// prepare keeps the driver's value.
uint ommxAppCustomIndexOf(uint driverCustomIndex, uint instanceId) {
  uvec4 record;
  if (!ommxRegInstanceRecord(driverCustomIndex, instanceId, record)) return driverCustomIndex;
  return OMMX_REG_FIELD(record, 0u, OMMX_REG_I_CUSTOM_INDEX_FLAGS) & 0xFFFFFFu;
}

// The layer hands the driver the application's geometries unchanged.
int ommxAppGeometryIndex(uint instanceId, int geometryIndex) { return geometryIndex; }
int ommxAppPrimitiveIndex(uint instanceId, int geometryIndex, int primitive) { return primitive; }

// Micromap geometry is built non-opaque and FORCE_OPAQUE is taken off its
// instances, so the driver returns every candidate that needs a record.
bool ommxDriverReturnsAll(bool micromapsEnabled) { return false; }

#include "ommx/candidate.glsl"

#endif  // OMMX_REGISTRY_GLSL
