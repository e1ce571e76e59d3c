#version 460
#extension GL_GOOGLE_include_directive : require
// vkCmdBuildMicromapsEXT on the GPU, in four passes (PASS 0..3) over one
// build info. The inputs are read only at device addresses within the
// ranges the layer found for them (trianglesAvail, dataAvail); the image is
// written only within [image, image + imageSize), imageSize being what the
// layer reported for the histogram and checked against the storage.
//   0  per block of 256 triangles: the sum of their data sizes
//   1  one workgroup: exclusive scan of the block sums
//   2  per triangle: its packed offset, its record in the image, and
//      {start, size | valid << 31, source offset} in scratch for pass 3
//   3  per word of the data area: the bytes of the triangle covering it
// A triangle whose record is undefined (unknown format, level past the
// limits, data outside the data buffer, record outside the triangle array)
// gets size 0 and a NONE record; a triangle whose packed data would pass the
// histogram's total (records that disagree with the histogram) gets a NONE
// record and leaves its bytes zero.
#include "common.glsl"

layout(local_size_x = 256) in;

OMMX_PUSH_BLOCK(OMMX_PUSH_BUILD);

const uint kValid = 0x80000000u;

uint64_t triScratch(uint i) { return pc.scratch + uint64_t(i) * 12ul; }
uint64_t blockScratch(uint b) {
  return pc.scratch + uint64_t(pc.triangleCount) * 12ul + uint64_t(b) * 4ul;
}

struct Tri {
  uint size;
  uint srcOffset;
  uint levelFormat;
};

Tri readTriangle(uint i) {
  Tri t = Tri(0u, 0u, 0u);
  const uint64_t at = uint64_t(i) * pc.stride;
  if (i >= pc.triangleCount || at + 8ul > pc.trianglesAvail) return t;
  const uint offset = loadWord(pc.triangles + at);
  const uint lf = loadWord(pc.triangles + at + 4ul);
  const uint level = lf & 0xFFFFu, format = lf >> 16u;
  if (format != OMMX_MM_FORMAT_2_STATE && format != OMMX_MM_FORMAT_4_STATE) return t;
  if (level > (format == OMMX_MM_FORMAT_2_STATE ? pc.max2 : pc.max4)) return t;
  const uint64_t size = triangleDataSize(level, format);
  if (uint64_t(offset) + size > pc.dataAvail) return t;
  t.size = uint(size);
  t.srcOffset = offset;
  t.levelFormat = lf;
  return t;
}

shared uint s[256];

// Inclusive (saturating) scan over the workgroup; s[] holds the result.
uint scanInclusive(uint v) {
  const uint lid = gl_LocalInvocationID.x;
  s[lid] = v;
  barrier();
  for (uint d = 1u; d < 256u; d <<= 1u) {
    const uint other = lid >= d ? s[lid - d] : 0u;
    barrier();
    s[lid] = satAdd(s[lid], other);
    barrier();
  }
  return s[lid];
}

uint exclusiveFromScan() {
  const uint lid = gl_LocalInvocationID.x;
  return lid > 0u ? s[lid - 1u] : 0u;
}

#if PASS == 0
void main() {
  const uint b = blockIndex();
  if (b >= pc.blockCount) return;  // uniform over the workgroup
  const uint total = scanInclusive(readTriangle(b * 256u + gl_LocalInvocationID.x).size);
  if (gl_LocalInvocationID.x == 255u) storeWord(blockScratch(b), total);
}
#elif PASS == 1
void main() {
  uint carry = 0u;
  for (uint base = 0u; base < pc.blockCount; base += 256u) {
    const uint i = base + gl_LocalInvocationID.x;
    const uint v = i < pc.blockCount ? loadWord(blockScratch(i)) : 0u;
    scanInclusive(v);
    if (i < pc.blockCount) storeWord(blockScratch(i), satAdd(carry, exclusiveFromScan()));
    carry = satAdd(carry, s[255]);
    barrier();
  }
}
#elif PASS == 2
void main() {
  const uint b = blockIndex();
  if (b >= pc.blockCount) return;
  const uint i = b * 256u + gl_LocalInvocationID.x;
  const Tri t = readTriangle(i);
  scanInclusive(t.size);
  const uint start = satAdd(loadWord(blockScratch(b)), exclusiveFromScan());
  if (i >= pc.triangleCount) return;
  const bool valid = t.size > 0u && uint64_t(start) + t.size <= uint64_t(pc.dataBytes);
  storeWord(triScratch(i), start);
  storeWord(triScratch(i) + 4ul, t.size | (valid ? kValid : 0u));
  storeWord(triScratch(i) + 8ul, t.srcOffset);
  const uint64_t record = pc.image + pc.recordsStart + uint64_t(i) * OMMX_MM_RECORD_BYTES;
  storeWord(record + 4u * OMMX_MM_R_DATA_OFFSET, valid ? pc.dataStart + start : 0u);
  storeWord(record + 4u * OMMX_MM_R_LEVEL_FORMAT, valid ? t.levelFormat : 0u);
}
#elif PASS == 3
uint startOf(uint t) { return loadWord(triScratch(t)); }

// The last triangle whose packed data starts at or before `pos`.
uint findTriangle(uint pos) {
  uint lo = 0u, hi = pc.triangleCount - 1u;
  while (lo < hi) {
    const uint mid = lo + (hi - lo + 1u) / 2u;
    if (startOf(mid) <= pos)
      lo = mid;
    else
      hi = mid - 1u;
  }
  return lo;
}

// Each invocation writes kChunkWords consecutive words of the
// data area (kChunkWords * 4 bytes): one search for the triangle at the chunk's start; a chunk
// inside one valid triangle's data (the bulk of large triangles) is a
// straight copy of 17 aligned source words, funnel-shifted; other chunks
// go word by word, and byte by byte at triangle boundaries. Memory
// accesses through device addresses dominate on lavapipe.
const uint kChunkWords = 64u;

uint dataWordBounded(uint a) {  // the 4-aligned data word at `a`, bytes past dataAvail read as 0
  return uint64_t(a) + 4ul <= pc.dataAvail
             ? loadWord(pc.data + a)
             : loadWordPartial(pc.data + a, uint(pc.dataAvail - min(uint64_t(a), pc.dataAvail)));
}

uint dataByteAt(uint t, uint pos) {  // the byte at packed position pos, 0 outside valid data
  while (t + 1u < pc.triangleCount && startOf(t + 1u) <= pos) ++t;
  const uint st = startOf(t), sv = loadWord(triScratch(t) + 4ul);
  if ((sv & kValid) == 0u || pos - st >= (sv & ~kValid)) return 0u;
  return loadByte(pc.data + loadWord(triScratch(t) + 8ul) + (pos - st));
}

void main() {
  const uint words = (pc.imageSize - pc.dataStart) / 4u;
  const uint chunks = (words + kChunkWords - 1u) / kChunkWords;
  for (uint c = invocationIndex(); c < chunks; c += invocationCount()) {
    const uint w0 = c * kChunkWords, p0 = w0 * 4u;
    const uint64_t dst = pc.image + pc.dataStart + p0;
    const uint n = min(kChunkWords, words - w0);
    if (pc.triangleCount == 0u || p0 >= pc.dataBytes) {
      for (uint j = 0u; j < n; ++j) storeWord(dst + 4u * j, 0u);  // padding
      continue;
    }
    const uint t = findTriangle(p0);
    const uint start = startOf(t), sizeValid = loadWord(triScratch(t) + 4ul);
    const uint64_t end = uint64_t(start) + (sizeValid & ~kValid);
    bool done = false;
    if (pc.dataAligned != 0u && (sizeValid & kValid) != 0u && n == kChunkWords &&
        uint64_t(p0) + 4u * kChunkWords <= end) {
      const uint src = loadWord(triScratch(t) + 8ul) + (p0 - start);
      const uint a = src & ~3u, shift = (src & 3u) * 8u;
      if (shift == 0u) {
        for (uint j = 0u; j < kChunkWords; ++j) storeWord(dst + 4u * j, loadWord(pc.data + a + 4u * j));
        done = true;
      } else if (uint64_t(a) + 4u * (kChunkWords + 1u) <= pc.dataAvail) {
        uint prev = loadWord(pc.data + a);
        for (uint j = 0u; j < kChunkWords; ++j) {
          const uint next = loadWord(pc.data + a + 4u * (j + 1u));
          storeWord(dst + 4u * j, (prev >> shift) | (next << (32u - shift)));
          prev = next;
        }
        done = true;
      }
    }
    if (done) continue;
    // Triangle boundaries, invalid triangles, unaligned data, buffer ends.
    for (uint j = 0u; j < n; ++j) {
      const uint p = p0 + 4u * j;
      uint word = 0u;
      for (uint k = 0u; k < 4u; ++k)
        if (p + k < pc.dataBytes) word |= dataByteAt(t, p + k) << (8u * k);
      storeWord(dst + 4u * j, word);
    }
  }
}
#endif
