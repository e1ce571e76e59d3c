#version 460
#extension GL_GOOGLE_include_directive : require
// Micromap copies. Every read stays inside the source's storage (or the
// source buffer's range for deserialization), every write inside the
// destination's storage (or the serialized size the source's header gives).
//   PASS 0  clone / compact: the image as it is (it is position independent)
//   PASS 1  serialize: the ommx::Micromap::serialize format
//   PASS 2  deserialize, one invocation: check the serialized header and
//           write the image header (or an INVALID one)
//   PASS 3  deserialize, per image word: usage, checked records, data
#include "common.glsl"

layout(local_size_x = 256) in;

#if PASS == 0
OMMX_PUSH_BLOCK(OMMX_PUSH_CLONE);

void main() {
  ImageHeader h;
  if (!readImageHeader(pc.src, min(pc.srcCapacity, pc.dstCapacity), h)) {
    if (invocationIndex() == 0u && pc.dstCapacity >= OMMX_MM_HEADER_BYTES) writeInvalidHeader(pc.dst);
    return;
  }
  for (uint w = invocationIndex(); w < h.imageSize / 4u; w += invocationCount())
    storeWord(pc.dst + 4ul * w, loadWord(pc.src + 4ul * w));
}

#elif PASS == 1
OMMX_PUSH_BLOCK(OMMX_PUSH_SERIALIZE);

void main() {
  ImageHeader h;
  readImageHeader(pc.src, pc.srcCapacity, h);  // a bad image serializes as an empty micromap
  const uint64_t total = serializedSizeOf(h);
  const uint usageEnd = OMMX_MM_SERIAL_HEADER_BYTES + h.usageCount * OMMX_MM_USAGE_BYTES;
  const uint recordsEnd = usageEnd + h.triangles * OMMX_MM_RECORD_BYTES;
  for (uint w = invocationIndex(); uint64_t(w) * 4ul < total; w += invocationCount()) {
    const uint q = w * 4u;
    uint v = 0u;
    if (w < 8u) {
      v = pc.version[w];
    } else if (q < OMMX_MM_SERIAL_HEADER_BYTES) {
      const uint64_t deserialized = uint64_t(h.triangles) * OMMX_MM_RECORD_BYTES + h.dataSize;
      switch (w) {
        case OMMX_MM_SERIAL_W_SERIALIZED_SIZE: v = uint(total); break;
        case OMMX_MM_SERIAL_W_SERIALIZED_SIZE + 1u: v = uint(total >> 32u); break;
        case OMMX_MM_SERIAL_W_DESERIALIZED_SIZE: v = uint(deserialized); break;
        case OMMX_MM_SERIAL_W_DESERIALIZED_SIZE + 1u: v = uint(deserialized >> 32u); break;
        case OMMX_MM_SERIAL_W_MAGIC: v = OMMX_MM_SERIAL_MAGIC; break;
        case OMMX_MM_SERIAL_W_VERSION: v = OMMX_MM_SERIAL_VERSION; break;
        case OMMX_MM_SERIAL_W_USAGE_COUNT: v = h.usageCount; break;
        case OMMX_MM_SERIAL_W_TRIANGLE_COUNT: v = h.triangles; break;
        case OMMX_MM_SERIAL_W_DATA_SIZE: v = h.dataSize; break;
        default: v = 0u; break;
      }
    } else if (q < usageEnd) {
      v = loadWord(pc.src + OMMX_MM_HEADER_BYTES + (q - OMMX_MM_SERIAL_HEADER_BYTES));
    } else if (q < recordsEnd) {
      const uint64_t record = pc.src + h.records + (q - usageEnd);
      v = loadWord(record);
      // The serialized dataOffset is relative to the data, as the host's.
      if (((q - usageEnd) & 4u) == 0u)
        v = (loadWord(record + 4ul) >> 16u) == OMMX_MM_FORMAT_NONE ? 0u : v - h.dataStart;
    } else {
      v = loadWord(pc.src + h.dataStart + (q - recordsEnd));  // the image pads its data to 8
    }
    storeWordPartial(pc.dst + q, v, uint(min(total - q, 4ul)));
  }
}

#else
OMMX_PUSH_BLOCK(OMMX_PUSH_DESERIALIZE);

uint srcWord(uint64_t at) {
  return at + 4ul <= pc.srcAvail ? loadWord(pc.src + at)
                                 : loadWordPartial(pc.src + at, uint(pc.srcAvail - min(at, pc.srcAvail)));
}

bool recordFormatOk(uint lf) {
  const uint level = lf & 0xFFFFu, format = lf >> 16u;
  if (format == OMMX_MM_FORMAT_2_STATE) return level <= pc.max2;
  if (format == OMMX_MM_FORMAT_4_STATE) return level <= pc.max4;
  return false;
}

#if PASS == 2
bool checkSerialized(out ImageHeader h) {
  h = ImageHeader(0u, 0u, 0u, 0u, 0u, 0u);
  if (pc.srcAvail < OMMX_MM_SERIAL_HEADER_BYTES) return false;
  for (uint w = 0u; w < 8u; ++w)
    if (loadWord(pc.src + 4u * w) != pc.version[w]) return false;
  if (srcWord(4u * OMMX_MM_SERIAL_W_MAGIC) != OMMX_MM_SERIAL_MAGIC ||
      srcWord(4u * OMMX_MM_SERIAL_W_VERSION) != OMMX_MM_SERIAL_VERSION)
    return false;
  h.usageCount = srcWord(4u * OMMX_MM_SERIAL_W_USAGE_COUNT);
  h.triangles = srcWord(4u * OMMX_MM_SERIAL_W_TRIANGLE_COUNT);
  h.dataSize = srcWord(4u * OMMX_MM_SERIAL_W_DATA_SIZE);
  const uint64_t total = serializedSizeOf(h);
  const uint64_t stated = uint64_t(srcWord(4u * OMMX_MM_SERIAL_W_SERIALIZED_SIZE)) |
                          uint64_t(srcWord(4u * OMMX_MM_SERIAL_W_SERIALIZED_SIZE + 4u)) << 32u;
  const uint64_t deserialized = uint64_t(srcWord(4u * OMMX_MM_SERIAL_W_DESERIALIZED_SIZE)) |
                                uint64_t(srcWord(4u * OMMX_MM_SERIAL_W_DESERIALIZED_SIZE + 4u)) << 32u;
  if (stated != total || total > pc.srcAvail || h.triangles > pc.maxTriangles ||
      deserialized != uint64_t(h.triangles) * OMMX_MM_RECORD_BYTES + h.dataSize)
    return false;
  const uint64_t records = OMMX_MM_RECORDS_OFFSET(uint64_t(h.usageCount));
  const uint64_t dataStart = OMMX_MM_DATA_OFFSET(records, uint64_t(h.triangles));
  const uint64_t size = OMMX_MM_IMAGE_SIZE(dataStart, uint64_t(h.dataSize));
  if (size > pc.dstCapacity || size > 0xFFFFFFF8ul) return false;
  // The histogram must be valid and count the records, as for a build.
  uint64_t counted = 0ul;
  for (uint u = 0u; u < h.usageCount; ++u) {
    const uint at = OMMX_MM_SERIAL_HEADER_BYTES + u * OMMX_MM_USAGE_BYTES;
    const uint count = srcWord(at), level = srcWord(at + 4u), format = srcWord(at + 8u);
    if (level > 0xFFFFu || !recordFormatOk(level | format << 16u)) return false;
    counted += count;
  }
  if (counted != h.triangles) return false;
  h.records = uint(records);
  h.dataStart = uint(dataStart);
  h.imageSize = uint(size);
  return true;
}

void main() {
  if (invocationIndex() != 0u) return;
  ImageHeader h;
  if (!checkSerialized(h)) {
    if (pc.dstCapacity >= OMMX_MM_HEADER_BYTES) writeInvalidHeader(pc.dst);
    return;
  }
  writeImageHeader(pc.dst, h, 0u);
}

#else  // PASS 3
void main() {
  ImageHeader h;
  if (!readImageHeader(pc.dst, pc.dstCapacity, h)) return;  // pass 2 refused the data
  const uint usageEnd = OMMX_MM_HEADER_BYTES + h.usageCount * OMMX_MM_USAGE_BYTES;
  const uint serialRecords = OMMX_MM_SERIAL_HEADER_BYTES + h.usageCount * OMMX_MM_USAGE_BYTES;
  const uint serialData = serialRecords + h.triangles * OMMX_MM_RECORD_BYTES;
  for (uint w = OMMX_MM_HEADER_WORDS + invocationIndex(); w < h.imageSize / 4u;
       w += invocationCount()) {
    const uint q = w * 4u;
    uint v = 0u;
    if (q < usageEnd) {
      v = srcWord(OMMX_MM_SERIAL_HEADER_BYTES + (q - OMMX_MM_HEADER_BYTES));
    } else if (q >= h.records && q < h.dataStart) {
      const uint at = serialRecords + ((q - h.records) & ~7u);
      const uint offset = srcWord(at), lf = srcWord(at + 4u);
      // A record must name a known format and level and data inside the
      // micromap's data, or the lookup could read outside the image.
      const bool ok = recordFormatOk(lf) &&
                      uint64_t(offset) + triangleDataSize(lf & 0xFFFFu, lf >> 16u) <= h.dataSize;
      if (ok) v = ((q - h.records) & 4u) == 0u ? h.dataStart + offset : lf;
    } else if (q >= h.dataStart && q - h.dataStart < h.dataSize) {
      const uint d = q - h.dataStart;
      v = srcWord(serialData + d);
      const uint n = h.dataSize - d;
      if (n < 4u) v &= (1u << (8u * n)) - 1u;
    }
    storeWord(pc.dst + q, v);
  }
}
#endif
#endif
