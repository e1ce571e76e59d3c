#version 460
// ommx-trace's default shader for KHR semantics: micromaps apply when the
// specialization constant 0 (gl_EnableOpacityMicromapEXT) is true.
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_EXT_opacity_micromap_ray_query_mode : require
#extension GL_GOOGLE_include_directive : require
layout(constant_id = 0) gl_EnableOpacityMicromapEXT;
#include "trace_body.glsl"
