// A program another project writes against the installed ommx: builds a
// micromap from the extension's own structures, reads a state back through
// the bird curve, and asks the pass to lower a module it must refuse. Exits
// non-zero (with the reason) if anything is not as the API documents.
#include <cstdint>
#include <cstdio>
#include <vector>

#include "ommx/constants.h"
#include "ommx/core/micromap.h"
#include "ommx/passes/lower_ray_queries.h"

int main() {
  // One level-1 4-state triangle: micro-triangles 0..3 = transparent, opaque,
  // unknown-transparent, unknown-opaque (2 bits each, LSB first).
  const ommx::MicromapUsageKHR usage{1, 1, OMMX_FORMAT_4_STATE};
  const ommx::MicromapTriangleKHR triangle{0, 1, OMMX_FORMAT_4_STATE};
  const std::vector<uint8_t> data{0b11100100};
  auto micromap = ommx::Micromap::build({{&usage, 1}, &triangle, sizeof(triangle), data});
  if (!micromap) {
    std::fprintf(stderr, "consumer: build failed: %s\n", micromap.message().c_str());
    return 1;
  }
  for (uint32_t i = 0; i < 4; ++i) {
    if (uint32_t(micromap->state(0, i)) != i) {
      std::fprintf(stderr, "consumer: state %u is %u\n", i, uint32_t(micromap->state(0, i)));
      return 1;
    }
  }
  ommx::RayQueryLowering lowering;
  const std::vector<uint32_t> notSpirv{0x12345678u, 0, 0, 0, 0};
  auto lowered = lowering.run(notSpirv, {});
  if (lowered.ok() || lowered.message().empty()) {
    std::fprintf(stderr, "consumer: the pass accepted a module with a bad magic number\n");
    return 1;
  }
  std::printf("consumer: ok (%llu-byte micromap; pass said \"%s\")\n",
              static_cast<unsigned long long>(micromap->size()), lowered.message().c_str());
  return 0;
}
