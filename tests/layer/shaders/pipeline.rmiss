#version 460
#extension GL_GOOGLE_include_directive : require
// Nothing committed: the flags the miss shader saw << 1.
#include "pipeline.glsl"
layout(location = 0) rayPayloadInEXT Payload payload;
void main() { payload.committed = gl_IncomingRayFlagsEXT << 1u; }
