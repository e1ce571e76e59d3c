#version 460
#extension GL_GOOGLE_include_directive : require
#include "omm_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
void main() {
  if (payload == OMM_SECOND_RAY) {  // the second ray missed
    records[ommRecord() + 12u] = gl_IncomingRayFlagsEXT;
    payload = 0u;
    return;
  }
  records[ommRecord()] = 0u;
  records[ommRecord() + 3u] = gl_IncomingRayFlagsEXT;
  payload = 0u;
}
