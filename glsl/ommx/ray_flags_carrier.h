/* How ray tracing pipelines carry the application's ray flags past the
 * driver (docs/ray-tracing.md, "The flags a ray was traced with").
 * OMMX_RAY_FLAGS_EMULATED (ommx/constants.h) must not reach the driver, yet
 * gl_IncomingRayFlagsEXT in any-hit, closest-hit, miss and intersection
 * shaders must report them, and the any-hit and intersection prologues need
 * them to classify candidates. A lowered OpTraceRayKHR therefore hands the
 * driver
 *   (flags & ~OMMX_RAY_FLAGS_EMULATED) | (flags & OMMX_RAY_FLAGS_EMULATED) << SHIFT
 * and every read of IncomingRayFlagsKHR undoes it:
 *   (incoming & ~MASK) ^ (incoming & MASK) >> SHIFT
 * One more carrier bit, ADDED_NO_OPAQUE, marks a NoOpaque that ommx added (a
 * pipeline without micromaps over a scene whose driver geometry is opaque
 * only by its micromap must get every candidate): the XOR then clears it.
 * The carrier bits are
 * defined by no ray flag, so traversal ignores them; the driver must keep
 * them in what IncomingRayFlagsKHR returns (lavapipe does; see the doc for
 * which drivers do not). Included by C++ and GLSL: #define only. */
#ifndef OMMX_RAY_FLAGS_CARRIER_H
#define OMMX_RAY_FLAGS_CARRIER_H

#define OMMX_RAY_CARRIER_SHIFT 16u
/* NoOpaque (0x2) << OMMX_RAY_CARRIER_SHIFT: the driver's NoOpaque is not the
 * application's. */
#define OMMX_RAY_CARRIER_ADDED_NO_OPAQUE 0x00020000u
/* OMMX_RAY_FLAGS_EMULATED << OMMX_RAY_CARRIER_SHIFT (Opaque 0x1, CullNoOpaque
 * 0x80, 0x400; spelled out so that this header stands alone), and the mark. */
#define OMMX_RAY_CARRIER_MASK 0x04830000u

#endif /* OMMX_RAY_FLAGS_CARRIER_H */
