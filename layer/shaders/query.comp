#version 460
#extension GL_GOOGLE_include_directive : require
// Emulated micromap query pools: 16 bytes per query, {u64 value, u32
// available, u32 0}, in a layer buffer.
//   PASS 0  vkCmdWriteMicromapsPropertiesEXT, one micromap, one invocation
//   PASS 1  vkCmdCopyQueryPoolResults into the application's buffer
#include "common.glsl"

layout(local_size_x = 64) in;

#if PASS == 0
OMMX_PUSH_BLOCK(OMMX_PUSH_QUERY_WRITE);

void main() {
  if (invocationIndex() != 0u) return;
  ImageHeader h;
  readImageHeader(pc.micromap, pc.capacity, h);  // a bad image reports an empty micromap's sizes
  const uint64_t value = pc.serialization != 0u ? serializedSizeOf(h) : uint64_t(h.imageSize);
  storeWord(pc.slot, uint(value));
  storeWord(pc.slot + 4ul, uint(value >> 32u));
  storeWord(pc.slot + 8ul, 1u);
  storeWord(pc.slot + 12ul, 0u);
}

#else
OMMX_PUSH_BLOCK(OMMX_PUSH_QUERY_COPY);

void main() {
  const uint i = invocationIndex();
  if (i >= pc.count) return;
  const uint64_t slot = pc.pool + uint64_t(pc.first + i) * 16ul;
  const uint lo = loadWord(slot), hi = loadWord(slot + 4ul), available = loadWord(slot + 8ul);
  const bool is64 = (pc.flags & 0x1u) != 0u, withAvailability = (pc.flags & 0x4u) != 0u,
             partial = (pc.flags & 0x8u) != 0u;
  const uint64_t d = pc.dst + uint64_t(i) * pc.stride;
  // Without PARTIAL, an unavailable query's value is not written (WAIT
  // needs nothing here: the writes come earlier in execution order).
  const bool writeValue = available != 0u || partial;
  if (is64) {
    if (writeValue) {
      storeWord(d, lo);
      storeWord(d + 4ul, hi);
    }
    if (withAvailability) {
      storeWord(d + 8ul, available);
      storeWord(d + 12ul, 0u);
    }
  } else {
    if (writeValue) storeWord(d, hi != 0u ? 0xFFFFFFFFu : lo);
    if (withAvailability) storeWord(d + 4ul, available);
  }
}
#endif
