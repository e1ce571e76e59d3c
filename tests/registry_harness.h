// The oracle of layer mode's registry lookup, before the layer uses it: a
// registry (glsl/ommx/registry_layout.h) built by hand in a host-visible
// buffer, driver BLASes and a TLAS prepared the way the layer prepares them
// (micromap geometry non-opaque, instance custom index = slot, instance
// flags 0x10/0x20 and, on micromap BLASes, FORCE_OPAQUE removed), micromap
// images from ommx::Micromap::deviceImage(). A lowered shader traces each
// sample point; every ray is compared with the C++ rules
// (ommx/core/opacity_rules.h) applied to what the registry says, and with
// docs/lowering.md's table where the registry says something undefined.
#pragma once

#include <array>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "ommx/core/micromap.h"
#include "ommx/core/opacity_rules.h"
#include "ommx/vkutil/acceleration_structure.h"
#include "ommx/vkutil/context.h"

// One geometry of a BLAS: primitive p of geometry g is the triangle
// (2p, 2g) (2p+1, 2g) (2p, 2g+1) in the BLAS's z = 0 plane.
struct RegGeometry {
  uint32_t primitiveCount = 1;
  bool opaque = false;  // the application's VK_GEOMETRY_OPAQUE_BIT_KHR
  // AABB geometry instead: primitive p is the box over the triangle's bounds,
  // z in [-0.1, 0.1] (a BLAS holds one kind). Its record is what the layer
  // writes for AABBs, OMMX_GEOMETRY_IS_AABBS | OMMX_GEOMETRY_OPAQUE; its
  // instances get SBT record offset 1 (the procedural hit group).
  bool aabb = false;
  // VkAccelerationStructureTrianglesOpacityMicromapEXT attached:
  bool hasMicromap = false;
  uint32_t indexType = ommx::kIndexTypeNone;
  std::vector<uint32_t> indices;  // raw, one per primitive (index type not NONE)
  uint32_t baseTriangle = 0;
  const ommx::Micromap* micromap = nullptr;  // null: VK_NULL_HANDLE
  // What the registry says instead of the truth (corrupt records):
  std::optional<uint32_t> recordPrimitiveCount;
  bool nullIndexCopy = false;
  // Edits the micromap's device image before it is uploaded.
  std::function<void(std::vector<uint8_t>&)> corruptImage;
};

struct RegBlas {
  std::vector<RegGeometry> geometries;
  std::optional<uint32_t> recordGeometryCount;  // corrupt: not the real count
  bool nullEntry = false;                       // the instance record's BLAS address is 0
  bool hasMicromaps() const;
};

// Where an instance's driver custom index (the slot) points.
enum class RegSlot {
  kPrepared,      // the TLAS's slot, which holds every instance's record
  kZero,          // 0: an instance the layer did not prepare
  kPastCapacity,  // a slot number past the registry's capacity
  kPastCount,     // a slot whose instance count is 0
};

struct RegInstance {
  uint32_t blas = 0;         // index into the BLAS list
  uint32_t flags = 0;        // the application's VkGeometryInstanceFlagsKHR
  uint32_t customIndex = 0;  // the application's (24 bits)
  RegSlot slot = RegSlot::kPrepared;
};

// A sample: barycentrics (u, v) on primitive `primitive` of geometry
// `geometry` of instance `instance`.
struct RegPoint {
  uint32_t instance = 0, geometry = 0, primitive = 0;
  float u = 0, v = 0;
};

struct RegScene {
  std::vector<RegBlas> blases;
  std::vector<RegInstance> instances;
  std::vector<RegPoint> points;
};

struct RegReport {
  uint64_t rays = 0, mismatches = 0;
  uint64_t perOutcome[3] = {0, 0, 0};  // expected 0/1/2 counts: the cases really vary
  uint64_t appCustomIndices = 0;       // rays whose expected custom index came from a record
  std::vector<std::string> firstMismatches;
  std::string error;
  double dispatchMs = 0;  // with timedDispatches > 0: the fastest dispatch
};

// A scene as the layer prepares it: the registry (at `address`, inside
// `registry`), the driver's BLASes and TLAS, and per point what the C++ rules
// say of the records (or of the driver's view where there are none).
struct RegBuiltScene {
  std::optional<ommx::vk::Buffer> registry;
  uint64_t address = 0;
  std::vector<ommx::vk::AccelerationStructure> blases;
  std::optional<ommx::vk::AccelerationStructure> tlas;
  struct Expect {
    bool aabb = false;
    ommx::TriangleOpacity opacity;  // geometryOpaque alone for AABBs
    uint32_t instanceFlags = 0;
    bool found = false;  // the slot holds the instance's record
    // The registry holds the geometry's record (for an AABB: what the
    // intersection prologue needs to cull it).
    bool described = false;
    uint32_t customIndex = 0;  // what a read of the custom index returns
  };
  std::vector<Expect> points;  // scene.points' order
  ommx::CandidateOutcome outcome(size_t point, uint32_t rayFlags) const;
};

// Builds `scene`; an error names what failed.
ommx::Result<RegBuiltScene> buildRegistryScene(ommx::vk::Context& ctx, const RegScene& scene,
                                               bool micromapsEnabled = true);

// Every point of every instance traced with each of `rayFlags` through
// `lowered`, which reads the registry at the address lowerFor() is given and
// has the bindings of tests/shaders/registry_shape.comp. `wordsPerRay` is 2
// for registry_shape.comp (outcome, custom index) and 1 for omm_shape.comp.
// `lowerFor` receives the registry's address and returns the lowered module.
RegReport runRegistryScene(ommx::vk::Context& ctx, const RegScene& scene,
                           const std::vector<uint32_t>& rayFlags,
                           const std::function<std::vector<uint32_t>(uint64_t)>& lowerFor,
                           uint32_t wordsPerRay = 2, bool micromapsEnabled = true,
                           uint32_t timedDispatches = 0);
