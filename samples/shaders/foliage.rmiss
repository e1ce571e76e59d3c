#version 460
#extension GL_GOOGLE_include_directive : require
#include "foliage_rt.glsl"
layout(location = 0) rayPayloadInEXT Payload payload;
void main() { payload.t = -1.0; }
