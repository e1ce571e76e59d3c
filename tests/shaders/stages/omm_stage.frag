#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require

layout(set = 0, binding = 0) uniform accelerationStructureEXT scene;
layout(push_constant) uniform P { uint flags; } pc;
layout(location = 0) in vec3 position; layout(location = 0) out vec4 color;
#include "common.glsl"
void main() { color = vec4(float(traceOnce(scene, position, pc.flags))); }
