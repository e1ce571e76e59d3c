#version 460
// An application's compute shader: it reads its descriptor set and push
// constants, which a layer dispatch recorded between its bind and its
// dispatch must not disturb.
layout(local_size_x = 1) in;
layout(set = 0, binding = 0) buffer Out { uint v[]; } outBuf;
layout(push_constant) uniform Push { uint a; uint b; } pc;
void main() {
  outBuf.v[0] = pc.a;
  outBuf.v[1] = pc.b;
}
