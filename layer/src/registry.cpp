// The registry (glsl/ommx/registry_layout.h): one host-visible buffer per
// device through which lowered shaders reach the micromaps of a candidate.
// The host hands out TLAS slots and BLAS entries when acceleration
// structures are created; what the entries hold is written by builds, on
// the GPU timeline (acceleration_structures.cpp).
#include <cstdlib>
#include <cstring>

#include "layer.h"
#include "ommx/registry_layout.h"

namespace ommx::layer {
namespace {

uint32_t roundUpToPowerOfTwo(uint32_t n) {
  uint32_t p = 1;
  while (p < n) p <<= 1;
  return p;
}

uint32_t* words(Registry& r) { return reinterpret_cast<uint32_t*>(r.buffer.mapped); }

uint8_t* blasEntry(Registry& r, uint32_t entry) {
  return r.buffer.mapped + words(r)[OMMX_REG_W_BLAS_OFFSET] + uint64_t(entry) * OMMX_REG_BLAS_BYTES;
}

uint64_t keyOf(Registry& r, uint32_t entry) {
  uint64_t k;
  std::memcpy(&k, blasEntry(r, entry) + OMMX_REG_B_KEY, 8);
  return k;
}

}  // namespace

VkDeviceAddress Registry::slotAddress(uint32_t slot) const {
  return buffer.address + OMMX_REG_HEADER_BYTES + uint64_t(slot) * OMMX_REG_SLOT_BYTES;
}

VkDeviceAddress Registry::blasEntryAddress(uint32_t entry) const {
  return buffer.address + OMMX_REG_HEADER_BYTES + uint64_t(slotCapacity) * OMMX_REG_SLOT_BYTES +
         uint64_t(entry) * OMMX_REG_BLAS_BYTES;
}

VkResult createRegistry(DeviceData& d) {
  Registry& r = d.registry;
  r.slotCapacity = d.instance->settings.maxTlas;
  r.blasCapacity = roundUpToPowerOfTwo(d.instance->settings.maxBlas);
  const uint64_t slotsOffset = OMMX_REG_HEADER_BYTES;
  const uint64_t blasOffset = slotsOffset + uint64_t(r.slotCapacity) * OMMX_REG_SLOT_BYTES;
  const uint64_t size = blasOffset + uint64_t(r.blasCapacity) * OMMX_REG_BLAS_BYTES;
  if (VkResult res = createLayerBuffer(d, size, true, r.buffer); res != VK_SUCCESS) return res;
  uint32_t* w = words(r);
  w[OMMX_REG_W_MAGIC] = OMMX_REG_MAGIC;
  w[OMMX_REG_W_VERSION] = OMMX_REG_VERSION;
  w[OMMX_REG_W_SLOT_CAPACITY] = r.slotCapacity;
  w[OMMX_REG_W_BLAS_CAPACITY] = r.blasCapacity;
  w[OMMX_REG_W_SLOTS_OFFSET] = uint32_t(slotsOffset);
  w[OMMX_REG_W_BLAS_OFFSET] = uint32_t(blasOffset);
  w[OMMX_REG_W_MAX_PROBE] = 0;
  return VK_SUCCESS;
}

void destroyRegistry(DeviceData& d) { destroyLayerBuffer(d, d.registry.buffer); }

uint32_t insertBlasEntry(DeviceData& d, VkDeviceAddress address) {
  Registry& r = d.registry;
  // Three quarters full at most, so that probe sequences stay short.
  if (!r.buffer.mapped || uint64_t(r.blasLive + 1) * 4 > uint64_t(r.blasCapacity) * 3)
    return kNoEntry;
  const uint32_t lo = uint32_t(address), hi = uint32_t(address >> 32);
  const uint32_t start = uint32_t(OMMX_REG_BLAS_HASH(lo, hi)) & (r.blasCapacity - 1);
  for (uint32_t k = 0; k < r.blasCapacity; ++k) {
    const uint32_t e = (start + k) & (r.blasCapacity - 1);
    const uint64_t key = keyOf(r, e);
    if (key != OMMX_REG_KEY_EMPTY && key != OMMX_REG_KEY_DELETED) continue;
    uint8_t* p = blasEntry(r, e);
    // Records before the key: a prep shader that finds the key then reads
    // an entry with no geometry until the BLAS is built.
    std::memset(p + 8, 0, OMMX_REG_BLAS_BYTES - 8);
    const uint64_t key64 = address;
    std::memcpy(p + OMMX_REG_B_KEY, &key64, 8);
    if (k + 1 > r.maxProbe) {
      r.maxProbe = k + 1;
      words(r)[OMMX_REG_W_MAX_PROBE] = r.maxProbe;
    }
    ++r.blasLive;
    return e;
  }
  return kNoEntry;
}

void eraseBlasEntry(DeviceData& d, uint32_t entry) {
  Registry& r = d.registry;
  if (entry >= r.blasCapacity) return;
  // A tombstone keeps the probe sequences through this entry intact.
  const uint64_t key = OMMX_REG_KEY_DELETED;
  std::memcpy(blasEntry(r, entry) + OMMX_REG_B_KEY, &key, 8);
  --r.blasLive;
}

uint32_t allocateSlot(DeviceData& d) {
  Registry& r = d.registry;
  if (!r.freeSlots.empty()) {
    const uint32_t s = r.freeSlots.back();
    r.freeSlots.pop_back();
    return s;
  }
  return r.nextSlot < r.slotCapacity ? r.nextSlot++ : 0;
}

void freeSlot(DeviceData& d, uint32_t slot) {
  if (slot == 0 || slot >= d.registry.slotCapacity) return;
  // No instance names a freed slot any more (its TLAS is gone); zeroing it
  // makes a stale read find no records.
  std::memset(
      d.registry.buffer.mapped + OMMX_REG_HEADER_BYTES + uint64_t(slot) * OMMX_REG_SLOT_BYTES, 0,
      OMMX_REG_SLOT_BYTES);
  d.registry.freeSlots.push_back(slot);
}

}  // namespace ommx::layer
