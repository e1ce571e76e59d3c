#version 460
#extension GL_GOOGLE_include_directive : require
#include "trace_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
hitAttributeEXT vec2 attribs;
void main() {
  uint i = gl_LaunchIDEXT.x;
  bool triangle = gl_HitKindEXT == gl_HitKindFrontFacingTriangleEXT ||
                  gl_HitKindEXT == gl_HitKindBackFacingTriangleEXT;
  results[i].type = triangle ? 1u : 2u;
  results[i].instance = uint(gl_InstanceID);
  results[i].geometry = uint(gl_GeometryIndexEXT);
  results[i].primitive = uint(gl_PrimitiveID);
  results[i].t = gl_HitTEXT;
  results[i].u = triangle ? attribs.x : 0.0;
  results[i].v = triangle ? attribs.y : 0.0;
}
