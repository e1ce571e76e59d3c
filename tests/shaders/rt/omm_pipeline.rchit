#version 460
#extension GL_GOOGLE_include_directive : require
#include "omm_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
hitAttributeEXT vec2 attribs;
void main() {
  uint at = ommRecord();
  records[at] = 2u;
  records[at + 3u] = gl_IncomingRayFlagsEXT;
  records[at + 6u] = uint(gl_InstanceCustomIndexEXT) | uint(gl_InstanceID) << 16u;
  records[at + 7u] = uint(gl_PrimitiveID) | uint(gl_GeometryIndexEXT) << 16u;
  records[at + 8u] = floatBitsToUint(attribs.x);
  records[at + 9u] = floatBitsToUint(attribs.y);
  records[at + 10u] = gl_HitKindEXT;
  payload = 2u;
}
