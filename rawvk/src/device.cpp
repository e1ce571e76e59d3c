#include "rawvk/device.h"

#include <cstdlib>
#include <cstring>

#include "rawvk/basics.h"
#include "rawvk/layer_path.h"

namespace rawvk {
namespace {

std::string joined(const std::vector<std::string>& dirs) {
  std::string s;
  for (const auto& d : dirs) s += (s.empty() ? "" : ", ") + d;
  return s;
}

}  // namespace

VKAPI_ATTR VkBool32 VKAPI_CALL Device::onMessage(VkDebugUtilsMessageSeverityFlagBitsEXT,
                                                 VkDebugUtilsMessageTypeFlagsEXT,
                                                 const VkDebugUtilsMessengerCallbackDataEXT* data,
                                                 void* self) {
  auto* d = static_cast<Device*>(self);
  std::lock_guard lock(d->messagesMutex_);
  d->messages_.push_back(data->pMessage ? data->pMessage : "(no message)");
  return VK_FALSE;
}

Device::Device(const DeviceOptions& options) {
  try {
    createInstance(options);
    pickPhysicalDevice(options);
    createDevice(options);
  } catch (...) {
    destroy();  // members are destroyed by the unwinding; the Vulkan objects are not
    throw;
  }
}

void Device::createInstance(const DeviceOptions& options) {
  std::vector<const char*> layers, extensions;
  if (options.ommxLayer) {
    // Folders the user named come first: the loader takes the first manifest
    // of a name, so say them when they may be the ones that answered.
    for (const char* var : {"VK_LAYER_PATH", "VK_ADD_LAYER_PATH"})
      if (const char* v = std::getenv(var); v && *v)
        layerSource += std::string(layerSource.empty() ? "" : ", ") + var + "=" + v;
    layerDir = findOmmxLayerDir();
    if (!layerDir.empty()) {
      layerSource += (layerSource.empty() ? "" : ", then ") + layerDir;
      addLayerPath(layerDir);
    }
    if (layerSource.empty()) layerSource = "the loader's own folders";
    if (!hasInstanceLayer(kOmmxLayerName))
      throw Error(std::string(kOmmxLayerName) + " is not available to the Vulkan loader: no " +
                  kOmmxLayerManifest + " in " + joined(ommxLayerSearchPath()) +
                  " nor in VK_ADD_LAYER_PATH / VK_LAYER_PATH / the loader's folders (build the "
                  "VkLayer_ommx_opacity_micromap target, or point VK_ADD_LAYER_PATH at the "
                  "folder holding its manifest)");
    layers.push_back(kOmmxLayerName);  // first: closest to the application
  }
  validation = options.validation && hasInstanceLayer(kValidationLayer);
  ValidationChain chain(onMessage, this);
  if (validation) {
    layers.push_back(kValidationLayer);
    extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
    extensions.push_back(VK_EXT_VALIDATION_FEATURES_EXTENSION_NAME);
  }
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_3;
  VkInstanceCreateInfo ii{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO,
                          validation ? &chain.messenger : nullptr};
  ii.pApplicationInfo = &app;
  ii.enabledLayerCount = uint32_t(layers.size());
  ii.ppEnabledLayerNames = layers.data();
  ii.enabledExtensionCount = uint32_t(extensions.size());
  ii.ppEnabledExtensionNames = extensions.data();
  check(vkCreateInstance(&ii, nullptr, &instance),
        std::string("vkCreateInstance with ") + (options.ommxLayer ? kOmmxLayerName : "no layer") +
            (validation ? " and VK_LAYER_KHRONOS_validation" : ""));
  if (validation)
    check(createMessenger(instance, chain.messenger, &messenger_),
          "vkCreateDebugUtilsMessengerEXT");
}

void Device::pickPhysicalDevice(const DeviceOptions& options) {
  uint32_t n = 0;
  vkEnumeratePhysicalDevices(instance, &n, nullptr);
  std::vector<VkPhysicalDevice> devices(n);
  vkEnumeratePhysicalDevices(instance, &n, devices.data());
  std::string seen;
  for (VkPhysicalDevice pd : devices) {
    VkPhysicalDeviceProperties p;
    vkGetPhysicalDeviceProperties(pd, &p);
    seen += (seen.empty() ? "" : ", ") + std::string(p.deviceName);
    if (options.requireLavapipe && std::strstr(p.deviceName, "llvmpipe") == nullptr) continue;
    physical = pd;
    deviceName = p.deviceName;
    break;
  }
  if (!physical)
    throw Error(n == 0 ? "no Vulkan device (is lavapipe installed? VK_DRIVER_FILES="
                         "/usr/share/vulkan/icd.d/lvp_icd.json selects it)"
                       : "no lavapipe device among: " + seen);
  for (const char* e :
       {VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME, VK_KHR_RAY_QUERY_EXTENSION_NAME})
    if (!hasDeviceExtension(physical, e)) throw Error(deviceName + " lacks " + e);
  if (options.ommxLayer && !hasDeviceExtension(physical, VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME))
    throw Error(std::string(kOmmxLayerName) + " is loaded (manifest in " +
                (layerDir.empty() ? "a folder the loader searched" : layerDir) + ") but " +
                deviceName +
                " does not offer VK_EXT_opacity_micromap through it (the layer offers it on "
                "devices that have VK_KHR_acceleration_structure)");
  vkGetPhysicalDeviceMemoryProperties(physical, &memory_);
  if (options.rayTracingPipeline &&
      !hasDeviceExtension(physical, VK_KHR_RAY_TRACING_PIPELINE_EXTENSION_NAME))
    throw Error(deviceName + " lacks " + VK_KHR_RAY_TRACING_PIPELINE_EXTENSION_NAME);
  micromapProperties.pNext = &rayTracingProperties;
  asProperties.pNext = options.ommxLayer ? static_cast<void*>(&micromapProperties)
                                         : static_cast<void*>(&rayTracingProperties);
  VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &asProperties};
  vkGetPhysicalDeviceProperties2(physical, &p2);
}

void Device::createDevice(const DeviceOptions& options) {
  VkPhysicalDeviceOpacityMicromapFeaturesEXT omm{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_OPACITY_MICROMAP_FEATURES_EXT};
  if (options.ommxLayer) {
    VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &omm};
    vkGetPhysicalDeviceFeatures2(physical, &f2);
    if (!omm.micromap)
      throw Error(deviceName +
                  " offers VK_EXT_opacity_micromap but reports the micromap feature "
                  "FALSE");
    omm.micromapCaptureReplay = omm.micromapHostCommands = VK_FALSE;
  }
  VkPhysicalDeviceRayTracingPipelineFeaturesKHR rt{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_FEATURES_KHR,
      options.ommxLayer ? &omm : nullptr};
  rt.rayTracingPipeline = VK_TRUE;
  void* afterRayQuery = options.rayTracingPipeline ? static_cast<void*>(&rt) : rt.pNext;
  VkPhysicalDeviceRayQueryFeaturesKHR rq{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_QUERY_FEATURES_KHR,
                                         afterRayQuery};
  rq.rayQuery = VK_TRUE;
  VkPhysicalDeviceAccelerationStructureFeaturesKHR as{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR, &rq};
  as.accelerationStructure = VK_TRUE;
  VkPhysicalDeviceVulkan13Features f13{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES, &as};
  f13.synchronization2 = VK_TRUE;
  VkPhysicalDeviceVulkan12Features f12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES, &f13};
  f12.bufferDeviceAddress = VK_TRUE;
  VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &f12};
  // Modules that address buffers through 64-bit device addresses (ommx's
  // layer-mode output, compiled by the layer benchmark on a plain device).
  VkPhysicalDeviceFeatures supported;
  vkGetPhysicalDeviceFeatures(physical, &supported);
  f2.features.shaderInt64 = supported.shaderInt64;
  std::vector<const char*> extensions = {VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME,
                                         VK_KHR_RAY_QUERY_EXTENSION_NAME,
                                         VK_KHR_DEFERRED_HOST_OPERATIONS_EXTENSION_NAME};
  if (options.ommxLayer) extensions.push_back(VK_EXT_OPACITY_MICROMAP_EXTENSION_NAME);
  if (options.rayTracingPipeline) extensions.push_back(VK_KHR_RAY_TRACING_PIPELINE_EXTENSION_NAME);
  const uint32_t family = computeQueueFamily(physical);
  if (family == UINT32_MAX) throw Error(deviceName + " has no compute queue");
  check(rawvk::createDevice(physical, family, &f2, extensions, &device),
        "vkCreateDevice on " + deviceName +
            (options.ommxLayer ? " with VK_EXT_opacity_micromap" : ""));
  vkGetDeviceQueue(device, family, 0, &queue);
  VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pi.queueFamilyIndex = family;
  check(vkCreateCommandPool(device, &pi, nullptr, &pool), "vkCreateCommandPool");
  auto load = [&](const char* name) {
    PFN_vkVoidFunction f = vkGetDeviceProcAddr(device, name);
    if (!f) throw Error(std::string("vkGetDeviceProcAddr(") + name + ") returned null");
    return f;
  };
#define RAWVK_LOAD(name) name = reinterpret_cast<PFN_vk##name>(load("vk" #name))
  RAWVK_LOAD(CreateAccelerationStructureKHR);
  RAWVK_LOAD(DestroyAccelerationStructureKHR);
  RAWVK_LOAD(GetAccelerationStructureBuildSizesKHR);
  RAWVK_LOAD(GetAccelerationStructureDeviceAddressKHR);
  RAWVK_LOAD(CmdBuildAccelerationStructuresKHR);
  if (options.rayTracingPipeline) {
    RAWVK_LOAD(CreateRayTracingPipelinesKHR);
    RAWVK_LOAD(GetRayTracingShaderGroupHandlesKHR);
    RAWVK_LOAD(CmdTraceRaysKHR);
  }
  if (options.ommxLayer) {
    RAWVK_LOAD(CreateMicromapEXT);
    RAWVK_LOAD(DestroyMicromapEXT);
    RAWVK_LOAD(GetMicromapBuildSizesEXT);
    RAWVK_LOAD(CmdBuildMicromapsEXT);
  }
#undef RAWVK_LOAD
}

Device::~Device() { destroy(); }

void Device::destroy() {
  if (device) {
    vkDeviceWaitIdle(device);
    for (Buffer& b : buffers_) {
      vkDestroyBuffer(device, b.buffer, nullptr);
      vkFreeMemory(device, b.memory, nullptr);
    }
    buffers_.clear();
    if (pool) vkDestroyCommandPool(device, pool, nullptr);
    vkDestroyDevice(device, nullptr);
    device = VK_NULL_HANDLE;
  }
  destroyMessenger(instance, messenger_);
  messenger_ = VK_NULL_HANDLE;
  if (instance) vkDestroyInstance(instance, nullptr);
  instance = VK_NULL_HANDLE;
}

uint32_t Device::hostVisibleType(uint32_t typeBits) const {
  const uint32_t type =
      findMemoryType(memory_, typeBits,
                     VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
  if (type == UINT32_MAX)
    throw Error(deviceName + " has no host-visible coherent memory type for the buffer");
  return type;
}

Buffer* Device::buffer(VkDeviceSize size, VkBufferUsageFlags usage, const std::string& what,
                       const void* data) {
  Buffer b;
  b.size = size;
  VkBufferCreateInfo bi{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  bi.size = size ? size : 4;  // a zero-sized buffer is invalid; empty inputs still bind one
  bi.usage = usage | VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT;
  check(vkCreateBuffer(device, &bi, nullptr, &b.buffer), "vkCreateBuffer (" + what + ")");
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(device, b.buffer, &req);
  VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO, nullptr,
                                  VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT};
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, &flags, req.size, 0};
  try {
    ai.memoryTypeIndex = hostVisibleType(req.memoryTypeBits);
    check(vkAllocateMemory(device, &ai, nullptr, &b.memory),
          "vkAllocateMemory (" + what + ", " + std::to_string(req.size) + " bytes)");
    check(vkBindBufferMemory(device, b.buffer, b.memory, 0), "vkBindBufferMemory (" + what + ")");
    check(vkMapMemory(device, b.memory, 0, VK_WHOLE_SIZE, 0, &b.mapped),
          "vkMapMemory (" + what + ")");
  } catch (...) {
    vkDestroyBuffer(device, b.buffer, nullptr);
    if (b.memory) vkFreeMemory(device, b.memory, nullptr);
    throw;
  }
  if (data && size) std::memcpy(b.mapped, data, size);
  VkBufferDeviceAddressInfo a{VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO, nullptr, b.buffer};
  b.address = vkGetBufferDeviceAddress(device, &a);
  buffers_.push_back(b);
  return &buffers_.back();
}

void Device::release(Buffer* buffer) {
  for (auto it = buffers_.begin(); it != buffers_.end(); ++it)
    if (&*it == buffer) {
      vkDestroyBuffer(device, it->buffer, nullptr);
      vkFreeMemory(device, it->memory, nullptr);
      buffers_.erase(it);
      return;
    }
}

VkCommandBuffer Device::begin() {
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO, nullptr, pool,
                                 VK_COMMAND_BUFFER_LEVEL_PRIMARY, 1};
  VkCommandBuffer cb;
  check(vkAllocateCommandBuffers(device, &ai, &cb), "vkAllocateCommandBuffers");
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  check(vkBeginCommandBuffer(cb, &bi), "vkBeginCommandBuffer");
  return cb;
}

void Device::submitAndWait(VkCommandBuffer cb) {
  check(vkEndCommandBuffer(cb), "vkEndCommandBuffer");
  check(submitWaitAndFree(device, queue, pool, cb), "vkQueueSubmit / vkQueueWaitIdle");
}

std::vector<std::string> Device::messages() const {
  std::lock_guard lock(messagesMutex_);
  return messages_;
}

}  // namespace rawvk
