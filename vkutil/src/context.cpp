#include "ommx/vkutil/context.h"

#include <cstdlib>
#include <cstring>
#include <filesystem>

#include "rawvk/basics.h"

namespace ommx::vk {
namespace {

constexpr const char* kLavapipeIcd = OMMX_LAVAPIPE_ICD;

const char* const kDeviceExtensions[] = {
    VK_KHR_ACCELERATION_STRUCTURE_EXTENSION_NAME,
    VK_KHR_RAY_QUERY_EXTENSION_NAME,
    VK_KHR_DEFERRED_HOST_OPERATIONS_EXTENSION_NAME,
};

}  // namespace

Status vkError(const char* call, VkResult r) {
  return Status::error(std::string(call) + " failed: " + resultName(r));
}

std::string resultName(VkResult r) {
  switch (r) {
#define OMMX_CASE(x) \
  case x:            \
    return #x;
    OMMX_CASE(VK_SUCCESS)
    OMMX_CASE(VK_NOT_READY)
    OMMX_CASE(VK_TIMEOUT)
    OMMX_CASE(VK_INCOMPLETE)
    OMMX_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
    OMMX_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    OMMX_CASE(VK_ERROR_INITIALIZATION_FAILED)
    OMMX_CASE(VK_ERROR_DEVICE_LOST)
    OMMX_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    OMMX_CASE(VK_ERROR_LAYER_NOT_PRESENT)
    OMMX_CASE(VK_ERROR_EXTENSION_NOT_PRESENT)
    OMMX_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    OMMX_CASE(VK_ERROR_INCOMPATIBLE_DRIVER)
    OMMX_CASE(VK_ERROR_TOO_MANY_OBJECTS)
    OMMX_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    OMMX_CASE(VK_ERROR_UNKNOWN)
    OMMX_CASE(VK_ERROR_INVALID_SHADER_NV)
#undef OMMX_CASE
    default:
      return "VkResult " + std::to_string(int(r));
  }
}

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    reset();
    allocations_ = std::move(o.allocations_);
    device_ = std::exchange(o.device_, VK_NULL_HANDLE);
    buffer_ = std::exchange(o.buffer_, VK_NULL_HANDLE);
    memory_ = std::exchange(o.memory_, VK_NULL_HANDLE);
    size_ = std::exchange(o.size_, 0);
    address_ = std::exchange(o.address_, 0);
    mapped_ = std::exchange(o.mapped_, nullptr);
  }
  return *this;
}

void Buffer::reset() {
  if (device_ == VK_NULL_HANDLE) return;
  if (buffer_) vkDestroyBuffer(device_, buffer_, nullptr);
  if (memory_) {
    vkFreeMemory(device_, memory_, nullptr);
    if (allocations_) --*allocations_;
  }
  allocations_.reset();
  device_ = VK_NULL_HANDLE;
  buffer_ = VK_NULL_HANDLE;
  memory_ = VK_NULL_HANDLE;
  mapped_ = nullptr;
  size_ = 0;
  address_ = 0;
}

VKAPI_ATTR VkBool32 VKAPI_CALL
Context::onDebugMessage(VkDebugUtilsMessageSeverityFlagBitsEXT, VkDebugUtilsMessageTypeFlagsEXT,
                        const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
  auto* self = static_cast<Context*>(user);
  std::lock_guard lock(self->messagesMutex_);
  self->messages_.push_back(data->pMessage ? data->pMessage : "(no message)");
  return VK_FALSE;
}

std::vector<std::string> Context::validationMessages() const {
  std::lock_guard lock(messagesMutex_);
  return messages_;
}

Result<std::unique_ptr<Context>> Context::create(const ContextOptions& options) {
  if (options.requireLavapipe && !std::getenv("VK_DRIVER_FILES") &&
      !std::getenv("VK_ICD_FILENAMES")) {
    // Keep the loader from probing drivers for hardware that is not there.
    if (!std::filesystem::exists(kLavapipeIcd))
      return Status::error(std::string("lavapipe ICD not found at ") + kLavapipeIcd +
                           "; install mesa-vulkan-drivers (scripts/setup.sh)");
    setenv("VK_DRIVER_FILES", kLavapipeIcd, 0);
  }

  std::unique_ptr<Context> ctx(new Context());
  ctx->validation_ = options.validation && rawvk::hasInstanceLayer(rawvk::kValidationLayer);

  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "ommx";
  app.apiVersion = VK_API_VERSION_1_2;
  std::vector<const char*> layers, extensions;
  VkDebugUtilsMessengerCreateInfoEXT messengerInfo{
      VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
  messengerInfo.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                                  VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
  messengerInfo.messageType =
      VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT;
  messengerInfo.pfnUserCallback = &Context::onDebugMessage;
  messengerInfo.pUserData = ctx.get();
  VkInstanceCreateInfo ici{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  if (ctx->validation_) {
    layers.push_back(rawvk::kValidationLayer);
    extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
    ici.pNext = &messengerInfo;
  }
  ici.pApplicationInfo = &app;
  ici.enabledLayerCount = uint32_t(layers.size());
  ici.ppEnabledLayerNames = layers.data();
  ici.enabledExtensionCount = uint32_t(extensions.size());
  ici.ppEnabledExtensionNames = extensions.data();
  if (VkResult r = vkCreateInstance(&ici, nullptr, &ctx->instance_); r != VK_SUCCESS)
    return vkError("vkCreateInstance", r);
  if (ctx->validation_) {
    rawvk::createMessenger(ctx->instance_, messengerInfo, &ctx->messenger_);
  }

  // Pick the device: lavapipe with ray queries, or any device with them.
  uint32_t n = 0;
  vkEnumeratePhysicalDevices(ctx->instance_, &n, nullptr);
  std::vector<VkPhysicalDevice> devices(n);
  vkEnumeratePhysicalDevices(ctx->instance_, &n, devices.data());
  std::string seen;
  for (VkPhysicalDevice pd : devices) {
    VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
    VkPhysicalDeviceProperties2 props{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &driver};
    vkGetPhysicalDeviceProperties2(pd, &props);
    seen += std::string(seen.empty() ? "" : ", ") + props.properties.deviceName;
    if (options.requireLavapipe && driver.driverID != VK_DRIVER_ID_MESA_LLVMPIPE) continue;
    bool ok = true;
    for (const char* e : kDeviceExtensions) ok = ok && rawvk::hasDeviceExtension(pd, e);
    if (!ok) {
      seen += " (no VK_KHR_ray_query)";
      continue;
    }
    ctx->physicalDevice_ = pd;
    ctx->deviceName_ = props.properties.deviceName;
    ctx->driverInfo_ = std::string(driver.driverName) + " " + driver.driverInfo;
    break;
  }
  if (!ctx->physicalDevice_)
    return Status::error(std::string("no ") + (options.requireLavapipe ? "lavapipe " : "") +
                         "device with VK_KHR_ray_query and VK_KHR_acceleration_structure (found: " +
                         (seen.empty() ? "none" : seen) +
                         "); lavapipe needs Mesa >= 24 from bookworm-backports (scripts/setup.sh)");

  VkPhysicalDeviceAccelerationStructurePropertiesKHR asProps{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_PROPERTIES_KHR};
  VkPhysicalDeviceProperties2 props2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &asProps};
  vkGetPhysicalDeviceProperties2(ctx->physicalDevice_, &props2);
  ctx->scratchAlignment_ = std::max(asProps.minAccelerationStructureScratchOffsetAlignment, 1u);
  vkGetPhysicalDeviceMemoryProperties(ctx->physicalDevice_, &ctx->memoryProperties_);
  VkPhysicalDeviceProperties limits;
  vkGetPhysicalDeviceProperties(ctx->physicalDevice_, &limits);
  ctx->maxAllocations_ = limits.limits.maxMemoryAllocationCount;

  ctx->queueFamily_ = rawvk::computeQueueFamily(ctx->physicalDevice_);
  if (ctx->queueFamily_ == UINT32_MAX) return Status::error("device has no compute queue");

  VkPhysicalDeviceRayQueryFeaturesKHR rq{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_QUERY_FEATURES_KHR};
  rq.rayQuery = VK_TRUE;
  // Ray tracing pipelines where the device has them (lavapipe from Mesa 25):
  // the pipeline tests need them, nothing else does.
  std::vector<const char*> deviceExtensions(std::begin(kDeviceExtensions),
                                            std::end(kDeviceExtensions));
  VkPhysicalDeviceRayTracingPipelineFeaturesKHR rtp{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_FEATURES_KHR};
  if (rawvk::hasDeviceExtension(ctx->physicalDevice_, VK_KHR_RAY_TRACING_PIPELINE_EXTENSION_NAME)) {
    VkPhysicalDeviceFeatures2 f2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2, &rtp};
    vkGetPhysicalDeviceFeatures2(ctx->physicalDevice_, &f2);
    if (rtp.rayTracingPipeline) {
      deviceExtensions.push_back(VK_KHR_RAY_TRACING_PIPELINE_EXTENSION_NAME);
      // Pipeline libraries of ray tracing pipelines, where the device has them.
      if (rawvk::hasDeviceExtension(ctx->physicalDevice_, VK_KHR_PIPELINE_LIBRARY_EXTENSION_NAME))
        deviceExtensions.push_back(VK_KHR_PIPELINE_LIBRARY_EXTENSION_NAME);
      rtp = {VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_FEATURES_KHR};
      rtp.rayTracingPipeline = VK_TRUE;
      rq.pNext = &rtp;
      ctx->rayTracingPipeline_ = true;
      VkPhysicalDeviceRayTracingPipelinePropertiesKHR rtProps{
          VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_RAY_TRACING_PIPELINE_PROPERTIES_KHR};
      VkPhysicalDeviceProperties2 p2{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2, &rtProps};
      vkGetPhysicalDeviceProperties2(ctx->physicalDevice_, &p2);
      ctx->rayTracingProperties_ = rtProps;
      ctx->rayTracingProperties_.pNext = nullptr;
    }
  }
  VkPhysicalDeviceAccelerationStructureFeaturesKHR as{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ACCELERATION_STRUCTURE_FEATURES_KHR, &rq};
  as.accelerationStructure = VK_TRUE;
  VkPhysicalDeviceVulkan12Features v12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES, &as};
  v12.bufferDeviceAddress = VK_TRUE;
  v12.storageBuffer8BitAccess = VK_TRUE;
  v12.scalarBlockLayout = VK_TRUE;
  if (VkResult r = rawvk::createDevice(ctx->physicalDevice_, ctx->queueFamily_, &v12,
                                       deviceExtensions, &ctx->device_);
      r != VK_SUCCESS)
    return vkError("vkCreateDevice", r);
  vkGetDeviceQueue(ctx->device_, ctx->queueFamily_, 0, &ctx->queue_);

  VkCommandPoolCreateInfo pci{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pci.flags = VK_COMMAND_POOL_CREATE_TRANSIENT_BIT;
  pci.queueFamilyIndex = ctx->queueFamily_;
  if (VkResult r = vkCreateCommandPool(ctx->device_, &pci, nullptr, &ctx->commandPool_);
      r != VK_SUCCESS)
    return vkError("vkCreateCommandPool", r);

#define OMMX_LOAD(name) \
  ctx->name = reinterpret_cast<PFN_##name>(vkGetDeviceProcAddr(ctx->device_, #name))
  OMMX_LOAD(vkCreateAccelerationStructureKHR);
  OMMX_LOAD(vkDestroyAccelerationStructureKHR);
  OMMX_LOAD(vkGetAccelerationStructureBuildSizesKHR);
  OMMX_LOAD(vkCmdBuildAccelerationStructuresKHR);
  OMMX_LOAD(vkGetAccelerationStructureDeviceAddressKHR);
  if (ctx->rayTracingPipeline_) {
    OMMX_LOAD(vkCreateRayTracingPipelinesKHR);
    OMMX_LOAD(vkGetRayTracingShaderGroupHandlesKHR);
    OMMX_LOAD(vkGetRayTracingShaderGroupStackSizeKHR);
    OMMX_LOAD(vkCmdTraceRaysKHR);
  }
#undef OMMX_LOAD
  return ctx;
}

Context::~Context() {
  if (device_) {
    vkDeviceWaitIdle(device_);
    if (commandPool_) vkDestroyCommandPool(device_, commandPool_, nullptr);
    vkDestroyDevice(device_, nullptr);
  }
  rawvk::destroyMessenger(instance_, messenger_);
  if (instance_) vkDestroyInstance(instance_, nullptr);
}

Result<Buffer> Context::createBuffer(VkDeviceSize size, VkBufferUsageFlags usage) {
  size = std::max<VkDeviceSize>(size, 16);
  Buffer b;
  b.device_ = device_;
  b.size_ = size;
  VkBufferCreateInfo bci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  bci.size = size;
  bci.usage = usage | VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT;
  if (VkResult r = vkCreateBuffer(device_, &bci, nullptr, &b.buffer_); r != VK_SUCCESS)
    return vkError("vkCreateBuffer", r);
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(device_, b.buffer_, &req);
  const uint32_t type = rawvk::findMemoryType(
      memoryProperties_, req.memoryTypeBits,
      VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT);
  if (type == UINT32_MAX) return Status::error("no host-visible coherent memory type");
  // Past the device's allocation limit drivers may fail in any way.
  if (*allocations_ >= maxAllocations_)
    return Status::error("createBuffer: the device allows " + std::to_string(maxAllocations_) +
                         " memory allocations and all are in use (one per buffer here)");
  VkMemoryAllocateFlagsInfo flags{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO};
  flags.flags = VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT;
  VkMemoryAllocateInfo mai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO, &flags};
  mai.allocationSize = req.size;
  mai.memoryTypeIndex = type;
  if (VkResult r = vkAllocateMemory(device_, &mai, nullptr, &b.memory_); r != VK_SUCCESS)
    return vkError("vkAllocateMemory", r);
  ++*allocations_;
  b.allocations_ = allocations_;
  vkBindBufferMemory(device_, b.buffer_, b.memory_, 0);
  if (VkResult r = vkMapMemory(device_, b.memory_, 0, VK_WHOLE_SIZE, 0, &b.mapped_);
      r != VK_SUCCESS)
    return vkError("vkMapMemory", r);
  std::memset(b.mapped_, 0, size);
  VkBufferDeviceAddressInfo ai{VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO};
  ai.buffer = b.buffer_;
  b.address_ = vkGetBufferDeviceAddress(device_, &ai);
  return b;
}

Result<Buffer> Context::createBuffer(const void* data, VkDeviceSize size,
                                     VkBufferUsageFlags usage) {
  Result<Buffer> b = createBuffer(size, usage);
  if (b && size) std::memcpy(b->data(), data, size);
  return b;
}

Status Context::submitAndWait(const std::function<void(VkCommandBuffer)>& record) {
  std::lock_guard lock(submitMutex_);
  VkCommandBufferAllocateInfo cai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  cai.commandPool = commandPool_;
  cai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  cai.commandBufferCount = 1;
  VkCommandBuffer cmd;
  if (VkResult r = vkAllocateCommandBuffers(device_, &cai, &cmd); r != VK_SUCCESS)
    return vkError("vkAllocateCommandBuffers", r);
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  vkBeginCommandBuffer(cmd, &bi);
  record(cmd);
  vkEndCommandBuffer(cmd);
  if (VkResult r = rawvk::submitWaitAndFree(device_, queue_, commandPool_, cmd); r != VK_SUCCESS)
    return vkError("vkQueueSubmit/vkQueueWaitIdle", r);
  return {};
}

}  // namespace ommx::vk
