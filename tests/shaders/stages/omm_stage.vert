#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require

layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(push_constant) uniform P { uint flags; } pc;
layout(location = 0) in vec3 position; layout(location = 0) flat out uint hit;
#include "common.glsl"
void main() { hit = traceOnce(scene, position, pc.flags); gl_Position = vec4(position, 1.0); }
