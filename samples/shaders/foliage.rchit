#version 460
#extension GL_GOOGLE_include_directive : require
#include "foliage_rt.glsl"
layout(location = 0) rayPayloadInEXT Payload payload;
hitAttributeEXT vec2 attribs;
void main() {
  payload.t = gl_HitTEXT;
  payload.kind = uint(gl_InstanceCustomIndexEXT);
  payload.prim = uint(gl_PrimitiveID);
  payload.bary = attribs;
}
