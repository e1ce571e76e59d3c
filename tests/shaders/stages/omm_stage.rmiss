#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_ray_tracing : require
layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(push_constant) uniform P { uint flags; } pc;
layout(location = 0) rayPayloadInEXT uint payload;
#include "common.glsl"
void main() { payload = traceOnce(scene, gl_WorldRayOriginEXT, pc.flags); }
