// The dispatch loading and hook lookup generated from the entry-point lists
// (entry_points.h).
#include "entry_points.h"

#include <cstring>

namespace ommx::layer {
namespace {

#define OMMX_PROVIDED_ENTRY(name) {"vk" #name, reinterpret_cast<PFN_vkVoidFunction>(name), true},
#define OMMX_HOOKED_ENTRY(name) {"vk" #name, reinterpret_cast<PFN_vkVoidFunction>(name), false},
#define OMMX_ALIAS_ENTRY(alias, name) \
  {"vk" #alias, reinterpret_cast<PFN_vkVoidFunction>(name), false},

const EntryPoint kDeviceEntryPoints[] = {OMMX_DEVICE_ENTRY_POINTS(
    OMMX_PROVIDED_ENTRY, OMMX_HOOKED_ENTRY, OMMX_ENTRY_IGNORE, OMMX_ALIAS_ENTRY)};
const EntryPoint kInstanceEntryPoints[] = {OMMX_INSTANCE_ENTRY_POINTS(
    OMMX_PROVIDED_ENTRY, OMMX_HOOKED_ENTRY, OMMX_ENTRY_IGNORE, OMMX_ALIAS_ENTRY)};

#undef OMMX_PROVIDED_ENTRY
#undef OMMX_HOOKED_ENTRY
#undef OMMX_ALIAS_ENTRY

template <size_t N>
const EntryPoint* find(const EntryPoint (&entries)[N], const char* name) {
  for (const EntryPoint& e : entries)
    if (std::strcmp(e.name, name) == 0) return &e;
  return nullptr;
}

}  // namespace

const EntryPoint* findDeviceEntryPoint(const char* name) { return find(kDeviceEntryPoints, name); }

const EntryPoint* findInstanceEntryPoint(const char* name) {
  return find(kInstanceEntryPoints, name);
}

// Each slot by its own name first; then the aliases, in list order, fill
// the slots still empty.
#define OMMX_LOAD_SLOT(name) vk.name = reinterpret_cast<PFN_vk##name>(next(handle, "vk" #name));
#define OMMX_LOAD_ALIAS(alias, name) \
  if (!vk.name) vk.name = reinterpret_cast<PFN_vk##name>(next(handle, "vk" #alias));

void loadDeviceDispatch(DeviceDispatch& vk, VkDevice handle, PFN_vkGetDeviceProcAddr next) {
  OMMX_DEVICE_ENTRY_POINTS(OMMX_ENTRY_IGNORE, OMMX_LOAD_SLOT, OMMX_LOAD_SLOT,
                           OMMX_ENTRY_IGNORE_ALIAS)
  OMMX_DEVICE_ENTRY_POINTS(OMMX_ENTRY_IGNORE, OMMX_ENTRY_IGNORE, OMMX_ENTRY_IGNORE, OMMX_LOAD_ALIAS)
}

void loadInstanceDispatch(InstanceDispatch& vk, VkInstance handle, PFN_vkGetInstanceProcAddr next) {
  OMMX_INSTANCE_ENTRY_POINTS(OMMX_ENTRY_IGNORE, OMMX_LOAD_SLOT, OMMX_LOAD_SLOT,
                             OMMX_ENTRY_IGNORE_ALIAS)
  OMMX_INSTANCE_ENTRY_POINTS(OMMX_ENTRY_IGNORE, OMMX_ENTRY_IGNORE, OMMX_ENTRY_IGNORE,
                             OMMX_LOAD_ALIAS)
}

#undef OMMX_LOAD_SLOT
#undef OMMX_LOAD_ALIAS

}  // namespace ommx::layer
