#version 460
// The conformance case shape under KHR semantics (GL_EXT_opacity_micromap_
// ray_query_mode), compiled by ommx-glslc.
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_EXT_opacity_micromap_ray_query_mode : require
#extension GL_GOOGLE_include_directive : require
const bool gl_EnableOpacityMicromapEXT = false;
#include "omm_shape_body.glsl"
