// ommx table lookup: "what is the micromap state of this candidate?", read
// from the buffer the runtime fills (layout: ommx/table_layout.h). These are
// the very functions the lowering pass links into shaders; a shader author
// may call them by hand (debug views, custom traversal). Before including,
// a shader may define OMMX_TABLES_SET and OMMX_TABLES_BINDING. This is the
// table backend of ommx/candidate.glsl (which it includes, and whose
// contract the functions at the end fulfil); ommx/registry.glsl is the
// layer's.
#ifndef OMMX_TABLES_GLSL
#define OMMX_TABLES_GLSL
#ifdef OMMX_BACKEND_GLSL
#error "ommx/tables.glsl and ommx/registry.glsl are two backends of one lookup: include one"
#endif
#define OMMX_BACKEND_GLSL

#include "ommx/micromap.glsl"
#include "ommx/table_layout.h"

#ifndef OMMX_TABLES_SET
#define OMMX_TABLES_SET 0
#endif
#ifndef OMMX_TABLES_BINDING
#define OMMX_TABLES_BINDING OMMX_DEFAULT_BINDING
#endif

layout(set = OMMX_TABLES_SET, binding = OMMX_TABLES_BINDING, std430) readonly buffer OmmxTables {
  uint ommxWords[];
};

// The instance record's flags word, or 0 for an instance the tables do not
// know (its candidates then keep the driver's view of opacity).
uint ommxInstanceFlagsWord(uint instanceIndex, uint instanceCount) {
  if (instanceIndex >= instanceCount) return 0u;
  return ommxWords[OMMX_HEADER_WORDS + instanceIndex * OMMX_INSTANCE_WORDS + OMMX_INSTANCE_FLAGS];
}

// The geometry record's word offset, or ~0u when the instance's BLAS has no
// such geometry (a BLAS the tables were not built for).
uint ommxGeometryRecord(uint instanceIndex, uint geometryIndex) {
  uint instance = OMMX_HEADER_WORDS + instanceIndex * OMMX_INSTANCE_WORDS;
  if (geometryIndex >= ommxWords[instance + OMMX_INSTANCE_GEOMETRY_COUNT]) return ~0u;
  return ommxWords[instance + OMMX_INSTANCE_GEOMETRIES] + geometryIndex * OMMX_GEOMETRY_WORDS;
}

// The raw micromap index of `primitive`, read as the geometry's index type
// from the densely packed copy the runtime made of the application's buffer.
uint ommxReadMicromapIndex(uint indexByteOffset, uint indexCode, uint primitive) {
  if (indexCode == OMMX_INDEX_CODE_NONE) return primitive;
  uint size = indexCode == OMMX_INDEX_CODE_UINT8 ? 1u : (indexCode == OMMX_INDEX_CODE_UINT16 ? 2u : 4u);
  uint address = indexByteOffset + primitive * size;
  uint word = ommxWords[address >> 2u];
  if (size == 4u) return word;
  return (word >> ((address & 3u) * 8u)) & (size == 1u ? 0xFFu : 0xFFFFu);
}

// The state of micro-triangle at barycentrics `bary` of micromap triangle
// `triangle` of the micromap whose records start at word `micromapRecords`.
uint ommxMicromapStateAt(uint micromapRecords, uint triangle, vec2 bary) {
  uint record = micromapRecords + triangle * OMMX_TRIANGLE_WORDS;
  uint dataOffset = ommxWords[record + OMMX_TRIANGLE_DATA_BYTE_OFFSET];
  uint levelFormat = ommxWords[record + OMMX_TRIANGLE_LEVEL_FORMAT];
  uint level = levelFormat & 0xFFFFu;
  uint format = levelFormat >> 16u;
  uint microIndex = ommxBirdCurveIndex(bary.x, bary.y, level);
  uint wordIndex, bitInWord;
  ommxStateBitAddress(dataOffset, format, microIndex, wordIndex, bitInWord);
  return ommxStateFromWord(ommxWords[wordIndex], bitInWord, format);
}

// Where a triangle candidate's opacity comes from (ommx::TriangleOpacity):
// the micromap state at `bary` of geometry record `geometry`, or, when no
// micromap is attached, the geometry's own opaque flag.
void ommxTriangleOpacity(uint geometry, uint primitive, vec2 bary, out bool micromapAttached,
                         out uint state, out bool geometryOpaque) {
  uint flags = ommxWords[geometry + OMMX_GEOMETRY_FLAGS];
  geometryOpaque = (flags & OMMX_GEOMETRY_OPAQUE) != 0u;
  micromapAttached = (flags & OMMX_GEOMETRY_HAS_MICROMAP) != 0u &&
                     primitive < ommxWords[geometry + OMMX_GEOMETRY_PRIMITIVE_COUNT];
  state = OMMX_STATE_TRANSPARENT;
  if (!micromapAttached) return;
  uint code = (flags & OMMX_GEOMETRY_INDEX_MASK) >> OMMX_GEOMETRY_INDEX_SHIFT;
  uint raw = ommxReadMicromapIndex(ommxWords[geometry + OMMX_GEOMETRY_INDEX_DATA], code, primitive);
  if (ommxSpecialIndexState(raw, ommxIndexTypeOfCode(code), state)) return;
  uint triangle = raw + ommxWords[geometry + OMMX_GEOMETRY_BASE_TRIANGLE];
  state = ommxMicromapStateAt(ommxWords[geometry + OMMX_GEOMETRY_MICROMAP], triangle, bary);
}

// ---- Partitioned geometry ---------------------------------------------------

// The application primitive of driver primitive `primitive` of geometry
// record `geometry` (whose flags word the caller has read): itself unless
// the record is a partition, else from its map, or ~0u past the end of the
// map (tables built for another BLAS), which reads as a triangle without a
// micromap.
uint ommxAppPrimitive(uint geometry, uint geometryFlags, uint primitive) {
  if ((geometryFlags & OMMX_GEOMETRY_IS_PARTITION) == 0u) return primitive;
  uint map = ommxWords[geometry + OMMX_GEOMETRY_PRIMITIVE_MAP];
  return primitive < ommxWords[map] ? ommxWords[map + 1u + primitive] : ~0u;
}

// Whether the driver was asked for every candidate (NoOpaque) of a ray query
// that micromaps do not apply to, because some driver geometry is opaque only
// by its micromap: the candidates' opacity must then come from the records.
bool ommxDriverReturnsAll(bool micromapsEnabled) {
  return !micromapsEnabled && (ommxWords[OMMX_HEADER_FLAGS] & OMMX_HEADER_OPAQUE_BY_MICROMAP) != 0u;
}

// ---- The backend contract of ommx/candidate.glsl ----------------------------

bool ommxCandidateSource(uint driverCustomIndex, uint instanceId, uint geometryIndex,
                         uint primitive, vec2 bary, bool triangle, bool micromapsEnabled,
                         out uint instanceFlags, out bool micromapAttached, out uint state,
                         out bool geometryOpaque) {
  micromapAttached = false;
  state = OMMX_STATE_TRANSPARENT;
  geometryOpaque = false;
  uint instanceCount = ommxWords[OMMX_HEADER_INSTANCE_COUNT];
  instanceFlags = ommxInstanceFlagsWord(instanceId, instanceCount);
  uint geometry = ~0u;
  // An instance the tables do not know has no record to look in, even when
  // the driver returns every candidate.
  if (instanceId < instanceCount && ((instanceFlags & OMMX_INSTANCE_NEEDS_LOOKUP) != 0u ||
                                     ommxDriverReturnsAll(micromapsEnabled)))
    geometry = ommxGeometryRecord(instanceId, geometryIndex);
  if (geometry == ~0u) return false;
  uint geometryFlags = ommxWords[geometry + OMMX_GEOMETRY_FLAGS];
  geometryOpaque = (geometryFlags & OMMX_GEOMETRY_OPAQUE) != 0u;
  primitive = ommxAppPrimitive(geometry, geometryFlags, primitive);
  if (triangle && micromapsEnabled)
    ommxTriangleOpacity(geometry, primitive, bary, micromapAttached, state, geometryOpaque);
  return true;
}

// The runtime leaves the application's custom indices in the TLAS.
uint ommxAppCustomIndexOf(uint driverCustomIndex, uint instanceId) { return driverCustomIndex; }

// The geometry record of a hit on partitioned geometry, or ~0u. Hits of
// instances without partitions cost the instance record's flags word.
// Barycentrics need no mapping: partitions move whole triangles.
uint ommxRemapRecord(uint instance, uint geometryIndex) {
  uint flags = ommxInstanceFlagsWord(instance, ommxWords[OMMX_HEADER_INSTANCE_COUNT]);
  if ((flags & OMMX_INSTANCE_REMAPS) == 0u) return ~0u;
  return ommxGeometryRecord(instance, geometryIndex);
}

int ommxAppGeometryIndex(uint instance, int geometryIndex) {
  uint record = ommxRemapRecord(instance, uint(geometryIndex));
  return record == ~0u ? geometryIndex : int(ommxWords[record + OMMX_GEOMETRY_APP_GEOMETRY]);
}

int ommxAppPrimitiveIndex(uint instance, int geometryIndex, int primitive) {
  uint record = ommxRemapRecord(instance, uint(geometryIndex));
  if (record == ~0u) return primitive;
  return int(ommxAppPrimitive(record, ommxWords[record + OMMX_GEOMETRY_FLAGS], uint(primitive)));
}

#include "ommx/candidate.glsl"

#endif  // OMMX_TABLES_GLSL
