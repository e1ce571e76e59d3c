#version 460
#extension GL_GOOGLE_include_directive : require
// What was committed, as the application sees it.
#include "pipeline.glsl"
layout(location = 0) rayPayloadInEXT Payload payload;
void main() {
  payload.committed = 1u | (gl_IncomingRayFlagsEXT << 1u);
  payload.customIndex = uint(gl_InstanceCustomIndexEXT);
  payload.instancePrimitive = (uint(gl_InstanceID) << 16u) | uint(gl_PrimitiveID);
}
