#version 460
// The conformance tests' case shape (docs/semantics.md section 6), written against
// GL_EXT_opacity_micromap: one ray straight down per sample point; the shader
// never confirms. Result: 2 if a triangle was committed (opaque), else 1 if
// rayQueryProceedEXT ever returned a triangle candidate (non-opaque), else 0
// (ignored or culled). Bit 8 flags a rayQueryGetRayFlagsEXT that does not
// return what the ray passed.
#extension GL_EXT_ray_query : require
#extension GL_EXT_opacity_micromap : require
#extension GL_GOOGLE_include_directive : require
#include "omm_shape_body.glsl"
