// What every ommx layer compute shader shares: raw access to device memory
// through 64-bit addresses (the layer binds no descriptor sets, so the
// application's stay bound), saturating sums, and the checks of a micromap
// device image (ommx/micromap_layout.h).
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_explicit_arithmetic_types_int8 : require
#extension GL_EXT_shader_8bit_storage : require

#include "ommx/layer_push_layout.h"
#include "ommx/micromap_layout.h"

layout(buffer_reference, std430, buffer_reference_align = 4) buffer Words { uint w[]; };
layout(buffer_reference, std430, buffer_reference_align = 1) buffer Bytes { uint8_t b[]; };

uint loadWord(uint64_t addr) { return Words(addr).w[0]; }
void storeWord(uint64_t addr, uint v) { Words(addr).w[0] = v; }
uint loadByte(uint64_t addr) { return uint(Bytes(addr).b[0]); }

// The word at the 4-aligned `addr` of which only the first `n` bytes may be
// touched (the end of a buffer whose size is not a multiple of 4).
uint loadWordPartial(uint64_t addr, uint n) {
  if (n >= 4u) return loadWord(addr);
  uint v = 0u;
  for (uint k = 0u; k < n; ++k) v |= loadByte(addr + k) << (8u * k);
  return v;
}
void storeWordPartial(uint64_t addr, uint v, uint n) {
  if (n >= 4u) {
    storeWord(addr, v);
    return;
  }
  for (uint k = 0u; k < n; ++k) Bytes(addr + k).b[0] = uint8_t((v >> (8u * k)) & 0xFFu);
}

// Sums of data sizes saturate: a sum past 4 GiB is past every valid micromap.
uint satAdd(uint a, uint b) {
  uint s = a + b;
  return s < a ? 0xFFFFFFFFu : s;
}

// Bytes of one triangle's states: ceil(4^level * bits / 8); the format's
// value is its bits per micro-triangle.
uint64_t triangleDataSize(uint level, uint format) {
  return ((uint64_t(1) << (2u * level)) * uint64_t(format) + 7ul) / 8ul;
}

// Workgroups may be laid out in two dimensions (more than 65535 blocks).
uint blockIndex() { return gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x; }
uint invocationIndex() { return blockIndex() * gl_WorkGroupSize.x + gl_LocalInvocationID.x; }
uint invocationCount() {
  return gl_NumWorkGroups.x * gl_NumWorkGroups.y * gl_WorkGroupSize.x;
}

struct ImageHeader {
  uint triangles, records, dataStart, dataSize, usageCount, imageSize;
};

// Reads and checks the header of the image at `image` whose storage holds
// `capacity` bytes. Returns false for anything the layer did not write
// (storage never built, overwritten, too small); an image with the INVALID
// flag is a consistent image with no triangles, and passes.
bool readImageHeader(uint64_t image, uint64_t capacity, out ImageHeader h) {
  h = ImageHeader(0u, OMMX_MM_HEADER_BYTES, OMMX_MM_HEADER_BYTES, 0u, 0u, OMMX_MM_HEADER_BYTES);
  if (capacity < OMMX_MM_HEADER_BYTES) return false;
  if (loadWord(image + 4u * OMMX_MM_W_MAGIC) != OMMX_MM_MAGIC ||
      loadWord(image + 4u * OMMX_MM_W_VERSION) != OMMX_MM_VERSION)
    return false;
  ImageHeader r;
  r.triangles = loadWord(image + 4u * OMMX_MM_W_TRIANGLE_COUNT);
  r.records = loadWord(image + 4u * OMMX_MM_W_RECORDS_OFFSET);
  r.dataStart = loadWord(image + 4u * OMMX_MM_W_DATA_OFFSET);
  r.dataSize = loadWord(image + 4u * OMMX_MM_W_DATA_SIZE);
  r.usageCount = loadWord(image + 4u * OMMX_MM_W_USAGE_COUNT);
  r.imageSize = loadWord(image + 4u * OMMX_MM_W_IMAGE_SIZE);
  const uint64_t records = OMMX_MM_RECORDS_OFFSET(uint64_t(r.usageCount));
  const uint64_t dataStart = OMMX_MM_DATA_OFFSET(records, uint64_t(r.triangles));
  const uint64_t size = OMMX_MM_IMAGE_SIZE(dataStart, uint64_t(r.dataSize));
  if (records != r.records || dataStart != r.dataStart || size != r.imageSize || size > capacity)
    return false;
  h = r;
  return true;
}

uint64_t serializedSizeOf(ImageHeader h) {
  return OMMX_MM_SERIALIZED_SIZE(uint64_t(h.usageCount), uint64_t(h.triangles),
                                 uint64_t(h.dataSize));
}

// Writes the header of `h` (word for word what ommx::micromapImageHeader
// gives on the host) with `flags`.
void writeImageHeader(uint64_t image, ImageHeader h, uint flags) {
  const uint64_t serialized = serializedSizeOf(h);
  storeWord(image + 4u * OMMX_MM_W_MAGIC, OMMX_MM_MAGIC);
  storeWord(image + 4u * OMMX_MM_W_VERSION, OMMX_MM_VERSION);
  storeWord(image + 4u * OMMX_MM_W_FLAGS, flags);
  storeWord(image + 4u * OMMX_MM_W_TRIANGLE_COUNT, h.triangles);
  storeWord(image + 4u * OMMX_MM_W_RECORDS_OFFSET, h.records);
  storeWord(image + 4u * OMMX_MM_W_DATA_OFFSET, h.dataStart);
  storeWord(image + 4u * OMMX_MM_W_DATA_SIZE, h.dataSize);
  storeWord(image + 4u * OMMX_MM_W_USAGE_COUNT, h.usageCount);
  storeWord(image + 4u * OMMX_MM_W_IMAGE_SIZE, h.imageSize);
  storeWord(image + 4u * OMMX_MM_W_SERIALIZED_SIZE_LO, uint(serialized));
  storeWord(image + 4u * OMMX_MM_W_SERIALIZED_SIZE_HI, uint(serialized >> 32u));
  storeWord(image + 4u * OMMX_MM_W_RESERVED, 0u);
}

// The header of an image with no triangles, flagged INVALID.
void writeInvalidHeader(uint64_t image) {
  writeImageHeader(image,
                   ImageHeader(0u, OMMX_MM_HEADER_BYTES, OMMX_MM_HEADER_BYTES, 0u, 0u,
                               OMMX_MM_HEADER_BYTES),
                   OMMX_MM_FLAG_INVALID);
}
