// The "bird curve": the order of micro-triangles inside a subdivided base
// triangle, as defined by the reference function
// BarycentricsToSpaceFillingCurveIndex of VK_KHR_opacity_micromap.
//
// A level-L base triangle is cut into 4^L micro-triangles on a lattice of
// N = 2^L steps per edge. A micro-triangle is named by its lattice cell
// (iu, iv) with iu + iv <= N - 1 and whether it is upright (the corner at
// (iu, iv) points away from the hypotenuse) or inverted (iu + iv <= N - 2).
#pragma once

#include <array>
#include <cstdint>

#include "ommx/constants.h"

namespace ommx {

// Highest subdivisionLevel the emulation supports for every format: the
// index arithmetic is 32-bit and 4^15 micro-triangles is the most that
// BarycentricsToSpaceFillingCurveIndex can address with 16-bit lattice
// coordinates interleaved into 32 bits.
inline constexpr uint32_t kMaxSubdivisionLevel = OMMX_MAX_SUBDIVISION_LEVEL;

struct MicroTriangleCell {
  uint32_t iu = 0;
  uint32_t iv = 0;
  bool upright = true;
  friend bool operator==(const MicroTriangleCell&, const MicroTriangleCell&) = default;
};

// A point in barycentric space: u weights vertex 1, v weights vertex 2.
struct Barycentric {
  double u = 0;
  double v = 0;
  friend bool operator==(const Barycentric&, const Barycentric&) = default;
};

// Bit-exact with the reference function, including its clamping of points
// outside the triangle. NaN inputs are unspecified (as in the reference).
uint32_t birdCurveIndex(float u, float v, uint32_t subdivisionLevel);

// The index of a lattice cell; the integer core of birdCurveIndex.
uint32_t birdCurveIndexOfCell(MicroTriangleCell cell, uint32_t subdivisionLevel);

// The inverse: the cell that has `index` at `subdivisionLevel`.
// Precondition: index < 4^subdivisionLevel.
MicroTriangleCell birdCurveCell(uint32_t index, uint32_t subdivisionLevel);

// The cell's three corners in barycentric space, counter-clockwise in (u, v).
std::array<Barycentric, 3> microTriangleVertices(MicroTriangleCell cell, uint32_t subdivisionLevel);

// Convenience: vertices of the micro-triangle with `index`.
std::array<Barycentric, 3> microTriangleVertices(uint32_t index, uint32_t subdivisionLevel);

}  // namespace ommx
