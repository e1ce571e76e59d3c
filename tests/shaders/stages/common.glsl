// One traced ray with micromap flags, shared by the per-stage shaders.
uint traceOnce(accelerationStructureEXT scene, vec3 origin, uint flags) {
  rayQueryEXT q;
  rayQueryInitializeEXT(q, scene, flags | gl_RayFlagsForceOpacityMicromap2StateEXT, 0xFF, origin, 0.0,
                        vec3(0, 0, -1), 10.0);
  while (rayQueryProceedEXT(q)) {
    if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionAABBEXT &&
        rayQueryGetIntersectionCandidateAABBOpaqueEXT(q))
      rayQueryGenerateIntersectionEXT(q, 1.0);
  }
  return rayQueryGetIntersectionTypeEXT(q, true) | rayQueryGetRayFlagsEXT(q) << 4;
}
