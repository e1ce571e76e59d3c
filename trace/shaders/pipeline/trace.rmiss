#version 460
#extension GL_GOOGLE_include_directive : require
#include "trace_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
void main() {
  uint i = gl_LaunchIDEXT.x;
  results[i].type = 0u;
  results[i].instance = results[i].geometry = results[i].primitive = 0u;
  results[i].t = results[i].u = results[i].v = 0.0;
}
