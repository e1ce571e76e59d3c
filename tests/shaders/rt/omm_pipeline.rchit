#version 460
#extension GL_GOOGLE_include_directive : require
#include "omm_pipeline.glsl"
layout(location = 0) rayPayloadInEXT uint payload;
hitAttributeEXT vec2 attribs;
#ifdef OMM_RECURSE
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
#endif
void main() {
  uint at = ommRecord();
#ifdef OMM_RECURSE
  if (payload == OMM_SECOND_RAY) {  // the second ray's hit
    records[at + 12u] = gl_IncomingRayFlagsEXT;
    payload = 2u;
    return;
  }
#endif
  records[at] = 2u;
  records[at + 3u] = gl_IncomingRayFlagsEXT;
  records[at + 6u] = uint(gl_InstanceCustomIndexEXT) | uint(gl_InstanceID) << 16u;
  records[at + 7u] = uint(gl_PrimitiveID) | uint(gl_GeometryIndexEXT) << 16u;
  records[at + 8u] = floatBitsToUint(attribs.x);
  records[at + 9u] = floatBitsToUint(attribs.y);
  records[at + 10u] = gl_HitKindEXT;
  payload = 2u;
#ifdef OMM_RECURSE
  // Recursion: the same ray again from closest-hit, with other flags; what
  // it meets comes back in the payload (2 hit, 0 miss).
  payload = OMM_SECOND_RAY;
  traceRayEXT(scene, push.secondFlags, 0xFF, 0, 0, 0, gl_WorldRayOriginEXT, 0.0,
              gl_WorldRayDirectionEXT, 2.0, 0);
#endif
}
