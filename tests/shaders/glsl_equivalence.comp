#version 460
// Runs every function of glsl/ommx/micromap.glsl over generated inputs so
// the test can compare the results with the C++ core bit for bit.
#extension GL_GOOGLE_include_directive : require
#include "ommx/micromap.glsl"

layout(local_size_x = 64) in;

struct Input {
  float u;
  float v;
  uint level;
  uint dataOffset;   // byte offset of a triangle in `words`
  uint format;
  uint microIndex;
  uint rawIndex;
  uint indexType;
  uint instanceFlags;
  uint rayFlags;
  uint state;        // for the opacity rules
  uint bools;        // bit 0: micromap attached, bit 1: geometry opaque
};
struct Output {
  uint birdIndex;
  uint decodedState;
  uint special;      // bit 8: is special, bits 0..7: state
  uint outcomes;     // bits 0..7: triangle outcome, 8..15: AABB outcome
};

layout(set = 0, binding = 0, std430) readonly buffer Inputs { Input inputs[]; };
layout(set = 0, binding = 1, std430) readonly buffer Data { uint words[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Outputs { Output outputs[]; };
layout(push_constant) uniform P { uint count; } pc;

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= pc.count) return;
  Input x = inputs[i];
  Output o;
  o.birdIndex = ommxBirdCurveIndex(x.u, x.v, x.level);
  uint wordIndex, bitInWord;
  ommxStateBitAddress(x.dataOffset, x.format, x.microIndex, wordIndex, bitInWord);
  o.decodedState = ommxStateFromWord(words[wordIndex], bitInWord, x.format);
  uint s;
  bool special = ommxSpecialIndexState(x.rawIndex, x.indexType, s);
  o.special = special ? (0x100u | s) : 0u;
  uint tri = ommxClassifyTriangle((x.bools & 1u) != 0u, x.state, (x.bools & 2u) != 0u,
                                  x.instanceFlags, x.rayFlags);
  uint aabb = ommxClassifyAabb((x.bools & 2u) != 0u, x.instanceFlags, x.rayFlags);
  o.outcomes = tri | (aabb << 8u);
  outputs[i] = o;
}
