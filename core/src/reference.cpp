#include "ommx/core/reference.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "ommx/core/bird_curve.h"

namespace ommx {
namespace {

using Vec3 = std::array<double, 3>;

Vec3 sub(Vec3 a, Vec3 b) { return {a[0] - b[0], a[1] - b[1], a[2] - b[2]}; }
Vec3 cross(Vec3 a, Vec3 b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
double dot(Vec3 a, Vec3 b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// How close to an edge (in barycentric units) or to tMin/tMax (relative) a
// decision must be before float traversal may legitimately go either way.
constexpr double kEdgeTolerance = 2e-5;
constexpr double kTTolerance = 1e-5;

// The world-to-object transform of a row-major 3x4 object-to-world matrix.
struct Affine {
  double m[3][4];
  Vec3 point(Vec3 p) const {
    return {m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + m[0][3],
            m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + m[1][3],
            m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + m[2][3]};
  }
  Vec3 vector(Vec3 p) const {
    return {m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2],
            m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2],
            m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2]};
  }
};

Affine inverse(const std::array<std::array<float, 4>, 3>& t) {
  const double a = t[0][0], b = t[0][1], c = t[0][2], d = t[1][0], e = t[1][1], f = t[1][2],
               g = t[2][0], h = t[2][1], k = t[2][2];
  const double det = a * (e * k - f * h) - b * (d * k - f * g) + c * (d * h - e * g);
  const double s = det != 0 ? 1.0 / det : 0.0;
  Affine r{};
  r.m[0][0] = (e * k - f * h) * s, r.m[0][1] = (c * h - b * k) * s, r.m[0][2] = (b * f - c * e) * s;
  r.m[1][0] = (f * g - d * k) * s, r.m[1][1] = (a * k - c * g) * s, r.m[1][2] = (c * d - a * f) * s;
  r.m[2][0] = (d * h - e * g) * s, r.m[2][1] = (b * g - a * h) * s, r.m[2][2] = (a * e - b * d) * s;
  for (int i = 0; i < 3; ++i)
    r.m[i][3] = -(r.m[i][0] * t[0][3] + r.m[i][1] * t[1][3] + r.m[i][2] * t[2][3]);
  return r;
}

// Distance of (u, v) from the nearest edge of its micro-triangle, in units of
// the base triangle's barycentrics.
double microEdgeDistance(double u, double v, uint32_t level) {
  const double n = double(1u << level);
  const double fu = u * n, fv = v * n, fw = (1 - u - v) * n;
  auto frac = [](double x) {
    const double f = x - std::floor(x);
    return std::min(f, 1 - f);
  };
  return std::min({frac(fu), frac(fv), frac(fw)}) / n;
}

// Where a triangle candidate's opacity comes from; sets `ambiguous` when the
// barycentrics lie on a micro-triangle boundary.
TriangleOpacity opacityOf(const Scene& scene, const SceneGeometry& g, uint32_t primitive, double u,
                          double v, bool& ambiguous) {
  TriangleOpacity op;
  op.geometryOpaque = g.opaque;
  if (!g.opacityMicromap || !scene.micromapsApply()) return op;
  const SceneMicromapBinding& b = *g.opacityMicromap;
  op.micromapAttached = true;
  const uint32_t raw = uint32_t(uint64_t(b.indices.empty() ? primitive : b.indices[primitive]));
  const uint32_t size = indexTypeSize(b.indexType);
  const uint32_t masked = size == 0 ? primitive : size == 4 ? raw : raw & ((1u << (8 * size)) - 1u);
  if (auto s = specialIndexState(masked, b.indexType)) {
    op.state = *s;
    return op;
  }
  const Micromap& m = scene.micromaps[size_t(b.micromap)];
  const uint32_t tri = masked + b.baseTriangle;
  const uint32_t level = m.triangles()[tri].subdivisionLevel;
  if (level > 0 && microEdgeDistance(u, v, level) < kEdgeTolerance) ambiguous = true;
  op.state = m.stateAt(tri, float(u), float(v));
  return op;
}

}  // namespace

ReferenceRay traceReference(const Scene& scene, const SceneRay& ray) {
  ReferenceRay out;
  const Vec3 worldOrigin = {ray.origin[0], ray.origin[1], ray.origin[2]};
  const Vec3 worldDir = {ray.direction[0], ray.direction[1], ray.direction[2]};
  const double tMin = ray.tMin, tMax = ray.tMax;
  const double tTol = kTTolerance * std::max(1.0, std::fabs(tMax));

  for (uint32_t i = 0; i < scene.instances.size(); ++i) {
    const SceneInstance& inst = scene.instances[i];
    if ((inst.mask & ray.cullMask & 0xFF) == 0) continue;
    const Affine toObject = inverse(inst.transform);
    const Vec3 o = toObject.point(worldOrigin), d = toObject.vector(worldDir);
    const SceneBlas& blas = scene.blases[inst.blas];
    for (uint32_t gi = 0; gi < blas.geometries.size(); ++gi) {
      const SceneGeometry& g = blas.geometries[gi];
      if (g.aabbs ? (ray.flags & kRaySkipAabbs) : (ray.flags & kRaySkipTriangles)) continue;
      for (uint32_t p = 0; p < g.primitiveCount(); ++p) {
        ReferenceCandidate c;
        c.instance = i, c.geometry = gi, c.primitive = p;
        if (g.aabbs) {
          const auto& box = g.boxes[p];
          double t0 = -INFINITY, t1 = INFINITY;
          double margin = INFINITY;
          for (int a = 0; a < 3; ++a) {
            if (d[a] == 0) {
              if (o[a] < box[a] || o[a] > box[a + 3]) t0 = INFINITY;
              margin = std::min({margin, std::fabs(o[a] - box[a]), std::fabs(o[a] - box[a + 3])});
              continue;
            }
            double ta = (box[a] - o[a]) / d[a], tb = (box[a + 3] - o[a]) / d[a];
            if (ta > tb) std::swap(ta, tb);
            t0 = std::max(t0, ta), t1 = std::min(t1, tb);
          }
          const double entry = std::max(t0, tMin);
          if (!(t0 <= t1 + tTol) || t1 < tMin - tTol || t0 > tMax + tTol) continue;
          c.type = 2;
          c.t = entry;
          c.ambiguous = std::fabs(t0 - t1) < tTol || std::fabs(t1 - tMin) < tTol ||
                        std::fabs(t0 - tMax) < tTol || margin < 1e-6;
          c.outcome = classifyAabbCandidate(g.opaque, inst.flags, ray.flags);
          out.candidates.push_back(c);
          continue;
        }
        const auto idx = g.triangle(p);
        const Vec3 v0 = {g.vertices[idx[0]][0], g.vertices[idx[0]][1], g.vertices[idx[0]][2]};
        const Vec3 v1 = {g.vertices[idx[1]][0], g.vertices[idx[1]][1], g.vertices[idx[1]][2]};
        const Vec3 v2 = {g.vertices[idx[2]][0], g.vertices[idx[2]][1], g.vertices[idx[2]][2]};
        const Vec3 e1 = sub(v1, v0), e2 = sub(v2, v0);
        const Vec3 pv = cross(d, e2);
        const double det = dot(e1, pv);
        if (std::fabs(det) < 1e-300) continue;
        const Vec3 s = sub(o, v0);
        const double u = dot(s, pv) / det;
        const Vec3 q = cross(s, e1);
        const double v = dot(d, q) / det;
        const double t = dot(e2, q) / det;
        const double edge = std::min({u, v, 1 - u - v});
        if (edge < -kEdgeTolerance || t < tMin - tTol || t > tMax + tTol) continue;
        c.type = 1;
        c.t = t, c.u = u, c.v = v;
        c.ambiguous =
            edge < kEdgeTolerance || std::fabs(t - tMin) < tTol || std::fabs(t - tMax) < tTol;
        // Facing: front when the determinant is positive (checked against
        // lavapipe by the conformance suite), inverted by FLIP_FACING.
        bool front = det > 0;
        if (inst.flags & kInstanceTriangleFlipFacing) front = !front;
        const bool cullDisabled = inst.flags & kInstanceTriangleFacingCullDisable;
        if (!cullDisabled && ((front && (ray.flags & kRayCullFrontFacingTriangles)) ||
                              (!front && (ray.flags & kRayCullBackFacingTriangles)))) {
          c.outcome = CandidateOutcome::kCulled;
        } else {
          c.outcome = classifyTriangleCandidate(opacityOf(scene, g, p, u, v, c.ambiguous),
                                                inst.flags, ray.flags);
        }
        out.candidates.push_back(c);
      }
    }
  }
  std::sort(out.candidates.begin(), out.candidates.end(),
            [](const ReferenceCandidate& a, const ReferenceCandidate& b) { return a.t < b.t; });

  // Traverse in t order: the closest acceptable hit is committed.
  for (const ReferenceCandidate& c : out.candidates) {
    if (c.outcome == CandidateOutcome::kIgnored || c.outcome == CandidateOutcome::kCulled) continue;
    if (out.trace.committed.type && c.t >= out.trace.committed.t) break;
    const bool returned = c.type == 2 || c.outcome == CandidateOutcome::kNonOpaque;
    if (returned)
      out.trace.candidates.push_back({c.type, c.instance, c.geometry, c.primitive, float(c.t)});
    const bool commits =
        c.type == 1 ? (c.outcome == CandidateOutcome::kOpaque || ray.confirm) : ray.confirm;
    if (commits) {
      out.trace.committed = {c.type,     c.instance, c.geometry, c.primitive,
                             float(c.t), float(c.u), float(c.v)};
      if (ray.flags & kRayTerminateOnFirstHit) break;
    }
  }
  return out;
}

namespace {

std::string describe(const Scene& scene, const ReferenceCandidate& c) {
  std::ostringstream s;
  s << (c.type == 1 ? "triangle" : "aabb") << " instance " << c.instance << " (blas "
    << scene.instances[c.instance].blas << ", flags 0x" << std::hex
    << scene.instances[c.instance].flags << std::dec << ") geometry " << c.geometry << " primitive "
    << c.primitive << " t " << c.t;
  if (c.type == 1) s << " barycentrics (" << c.u << ", " << c.v << ")";
  s << ": " << toString(c.outcome);
  return s.str();
}

bool same(const ReferenceCandidate& r, uint32_t type, uint32_t instance, uint32_t geometry,
          uint32_t primitive) {
  return r.type == type && r.instance == instance && r.geometry == geometry &&
         r.primitive == primitive;
}

}  // namespace

std::string checkRay(const Scene& scene, uint32_t index, const RayTrace& device) {
  const SceneRay& ray = scene.rays[index];
  const ReferenceRay ref = traceReference(scene, ray);
  std::ostringstream problems;
  auto find = [&](uint32_t type, uint32_t i, uint32_t g, uint32_t p) -> const ReferenceCandidate* {
    for (const auto& c : ref.candidates)
      if (same(c, type, i, g, p)) return &c;
    return nullptr;
  };
  auto wasReturned = [&](uint32_t type, uint32_t i, uint32_t g, uint32_t p) {
    for (const TraceCandidate& dc : device.candidates)
      if (dc.type == type && dc.instance == i && dc.geometry == g && dc.primitive == p) return true;
    return false;
  };
  const bool terminate = ray.flags & kRayTerminateOnFirstHit;
  const float tTol = float(kTTolerance * std::max(1.0, std::fabs(double(ray.tMax)))) * 4;

  // Committed hit.
  const TraceHit& got = device.committed;
  const TraceHit& want = ref.trace.committed;
  if (got.type != 0) {
    const ReferenceCandidate* c = find(got.type, got.instance, got.geometry, got.primitive);
    const bool acceptable =
        c &&
        (c->ambiguous ||
         (c->outcome != CandidateOutcome::kIgnored && c->outcome != CandidateOutcome::kCulled &&
          (c->type == 1 ? (c->outcome == CandidateOutcome::kOpaque || ray.confirm) : ray.confirm)));
    // A non-opaque candidate (and any AABB) is committed only after the
    // shader saw it: committing one that was never returned means traversal
    // took it for opaque.
    const bool returned = wasReturned(got.type, got.instance, got.geometry, got.primitive);
    const bool mustHaveBeenReturned =
        c && !c->ambiguous && (c->type == 2 || c->outcome == CandidateOutcome::kNonOpaque);
    if (!acceptable)
      problems << "  committed " << (c ? describe(scene, *c) : "a hit the scene does not have")
               << "\n";
    else if (mustHaveBeenReturned && !returned)
      problems << "  committed " << describe(scene, *c) << " without returning it first\n";
    else if (c->type == 1 && (std::fabs(got.u - c->u) > 1e-3 || std::fabs(got.v - c->v) > 1e-3 ||
                              std::fabs(got.t - c->t) > tTol + 1e-4 * std::fabs(c->t)))
      problems << "  committed barycentrics (" << got.u << ", " << got.v << ") t " << got.t
               << " for " << describe(scene, *c) << "\n";
    else if (!terminate && want.type && !c->ambiguous && got.t > want.t + tTol) {
      const ReferenceCandidate* w = find(want.type, want.instance, want.geometry, want.primitive);
      if (!w || !w->ambiguous)
        problems << "  committed t " << got.t
                 << " but a closer hit must be committed: " << (w ? describe(scene, *w) : "?")
                 << "\n";
    }
  } else if (want.type) {
    const ReferenceCandidate* w = find(want.type, want.instance, want.geometry, want.primitive);
    bool anyCertain = false;  // some committable hit that is not ambiguous
    for (const auto& c : ref.candidates)
      if (!c.ambiguous && c.outcome != CandidateOutcome::kIgnored &&
          c.outcome != CandidateOutcome::kCulled &&
          (c.type == 1 ? (c.outcome == CandidateOutcome::kOpaque || ray.confirm) : ray.confirm))
        anyCertain = true;
    if (anyCertain)
      problems << "  committed nothing, expected " << (w ? describe(scene, *w) : "a hit") << "\n";
  }

  // Candidates that must not be returned, and ones that must.
  for (const TraceCandidate& dc : device.candidates) {
    const ReferenceCandidate* c = find(dc.type, dc.instance, dc.geometry, dc.primitive);
    if (!c) {
      problems << "  returned a candidate the ray does not meet: instance " << dc.instance
               << " geometry " << dc.geometry << " primitive " << dc.primitive << "\n";
    } else if (!c->ambiguous && (c->outcome == CandidateOutcome::kIgnored ||
                                 c->outcome == CandidateOutcome::kCulled ||
                                 (c->type == 1 && c->outcome == CandidateOutcome::kOpaque))) {
      problems << "  returned " << describe(scene, *c) << "\n";
    }
  }
  if (!terminate) {
    const float limit = got.type ? got.t : INFINITY;
    for (const auto& c : ref.candidates) {
      const bool mustReturn =
          !c.ambiguous && (c.type == 2 ? c.outcome != CandidateOutcome::kCulled
                                       : c.outcome == CandidateOutcome::kNonOpaque);
      if (!mustReturn || c.t >= double(limit) - tTol) continue;
      const bool returned = wasReturned(c.type, c.instance, c.geometry, c.primitive);
      if (!returned) problems << "  did not return " << describe(scene, c) << "\n";
    }
  }
  if (problems.str().empty()) return {};
  std::ostringstream s;
  s << "rays[" << index << "] origin (" << ray.origin[0] << ", " << ray.origin[1] << ", "
    << ray.origin[2] << ") direction (" << ray.direction[0] << ", " << ray.direction[1] << ", "
    << ray.direction[2] << ") flags 0x" << std::hex << ray.flags << std::dec
    << (ray.confirm ? " confirm" : " ignore") << ":\n"
    << problems.str();
  return s.str();
}

Status validateScene(const Scene& scene) {
  for (size_t b = 0; b < scene.blases.size(); ++b)
    for (size_t g = 0; g < scene.blases[b].geometries.size(); ++g) {
      const SceneGeometry& geo = scene.blases[b].geometries[g];
      const std::string at =
          "blases[" + std::to_string(b) + "].geometries[" + std::to_string(g) + "]";
      if (geo.aabbs != scene.blases[b].geometries[0].aabbs)
        return Status::error(at +
                             ": a BLAS cannot mix triangle and AABB geometries (Vulkan requires "
                             "one geometry type per BLAS)");
      if (!geo.aabbs) {
        if (geo.indices.empty() && geo.vertices.size() % 3)
          return Status::error(at + ".vertices: " + std::to_string(geo.vertices.size()) +
                               " vertices without indices is not a whole number of triangles");
        if (geo.indices.size() % 3)
          return Status::error(at + ".indices: " + std::to_string(geo.indices.size()) +
                               " indices is not a whole number of triangles");
        for (size_t i = 0; i < geo.indices.size(); ++i)
          if (geo.indices[i] >= geo.vertices.size())
            return Status::error(at + ".indices[" + std::to_string(i) + "]: vertex " +
                                 std::to_string(geo.indices[i]) + " is past the " +
                                 std::to_string(geo.vertices.size()) + " vertices");
      }
      if (!geo.opacityMicromap) continue;
      const SceneMicromapBinding& m = *geo.opacityMicromap;
      const std::string mat = at + ".opacityMicromap";
      if (geo.aabbs) return Status::error(mat + ": AABB geometry cannot have a micromap");
      if (m.micromap >= int32_t(scene.micromaps.size()))
        return Status::error(mat + ".micromap: " + std::to_string(m.micromap) + " is past the " +
                             std::to_string(scene.micromaps.size()) + " micromaps");
      if (m.indexType != kIndexTypeNone && m.indices.size() != geo.primitiveCount())
        return Status::error(mat + ".indices: " + std::to_string(m.indices.size()) +
                             " indices for " + std::to_string(geo.primitiveCount()) + " triangles");
      const uint32_t size = indexTypeSize(m.indexType);
      const uint32_t available =
          m.micromap < 0 ? 0 : scene.micromaps[size_t(m.micromap)].triangleCount();
      for (uint32_t t = 0; t < geo.primitiveCount(); ++t) {
        const std::string it = mat + ".indices[" + std::to_string(t) + "]";
        int64_t k = m.indexType == kIndexTypeNone ? int64_t(t) : m.indices[t];
        if (k >= -4 && k <= -1) {
          if (m.indexType == kIndexTypeNone)
            return Status::error(it + ": special indices need an index type");
          continue;
        }
        const int64_t maxValue = size == 1 ? 0xFF : size == 2 ? 0xFFFF : 0xFFFFFFFFll;
        if (k < 0 || (size && k > maxValue))
          return Status::error(it + ": " + std::to_string(k) + " does not fit the index type");
        if (specialIndexState(uint32_t(k), m.indexType)) continue;  // written unsigned
        if (m.micromap < 0)
          return Status::error(it + ": micromap is null but " + std::to_string(k) +
                               " is not a special index");
        if (uint64_t(k) + m.baseTriangle >= available)
          return Status::error(it + ": " + std::to_string(k) + " + baseTriangle " +
                               std::to_string(m.baseTriangle) + " is past the micromap's " +
                               std::to_string(available) + " triangles");
      }
    }
  for (size_t i = 0; i < scene.instances.size(); ++i)
    if (scene.instances[i].blas >= scene.blases.size())
      return Status::error("instances[" + std::to_string(i) +
                           "].blas: " + std::to_string(scene.instances[i].blas) + " is past the " +
                           std::to_string(scene.blases.size()) + " blases");
  return {};
}

}  // namespace ommx
