#version 460
#extension GL_GOOGLE_include_directive : require
#include "omm_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
void main() {
  records[ommRecord()] = 0u;
  records[ommRecord() + 3u] = gl_IncomingRayFlagsEXT;
  payload = 0u;
}
