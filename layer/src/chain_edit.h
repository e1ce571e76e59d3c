// Changing what the driver sees of a pNext chain without writing to the
// application's structures. Those are const inputs: they may live in
// read-only memory, and other threads may read them during the call (the
// same create info used for pipelines compiled on several threads). So the
// part of the chain the layer changes is copied: every structure from the
// head to the last one the caller names, the copy of that one linking on to
// the application's remaining structures unchanged.
//
// Copying needs each structure's size, known for every sType of the Vulkan
// headers the layer was built with (generated from vk.xml). A structure of
// an sType they do not know (a newer extension's) cannot be copied; the edit
// then falls back to changing the application's structures for the call and
// restoring them when the ChainEdit is destroyed, as a driver-side layer
// cannot do better.
#pragma once

#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <utility>
#include <vector>

namespace ommx::layer {

// sizeof the structure with this sType, or 0 when the headers do not know it.
size_t structureSize(VkStructureType sType);

class ChainEdit {
 public:
  // `head`: the chain as the application gave it. `edited`: the sTypes the
  // caller will find() or remove().
  ChainEdit(const void* head, std::initializer_list<VkStructureType> edited);
  ChainEdit(const ChainEdit&) = delete;
  ChainEdit& operator=(const ChainEdit&) = delete;
  ~ChainEdit();

  // What to pass to the driver.
  const void* head() const { return head_; }
  // False when the chain held a structure of unknown size before the last
  // edited one, so that the edits are made in place (and undone by the
  // destructor).
  bool copied() const { return copied_; }

  // The first structure of `sType` (one of the edited sTypes), for the
  // caller to change; null when the chain has none.
  template <class T>
  T* find(VkStructureType sType) {
    return static_cast<T*>(findStructure(sType, sizeof(T)));
  }
  // Takes the first structure of `sType` (an edited sType) out of the chain
  // the driver sees.
  void remove(VkStructureType sType);

 private:
  void* findStructure(VkStructureType sType, size_t size);

  const void* head_ = nullptr;
  bool copied_ = true;
  // The copies (8-byte aligned, as every Vulkan structure's members are).
  std::vector<std::unique_ptr<uint64_t[]>> storage_;
  // In place: the application's structures as they were, to put back.
  struct Saved {
    void* where;
    std::unique_ptr<uint64_t[]> bytes;
    size_t size;
  };
  std::vector<Saved> saved_;
  // In place: a removal to undo (the predecessor's pNext, or the head).
  struct Unlinked {
    VkBaseOutStructure* prev;
    VkBaseOutStructure* removed;
  };
  std::vector<Unlinked> unlinked_;
};

}  // namespace ommx::layer
