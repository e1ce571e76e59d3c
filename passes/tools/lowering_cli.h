// The lowering options ommx-opt and ommx-glslc share, parsed one way.
#pragma once

#include <cstdio>
#include <exception>
#include <functional>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "ommx/passes/lower_ray_queries.h"

namespace ommx::cli {

// Walks a command line in spirv-opt's conventions: "--opt value" and
// "--opt=value" both give `name` "--opt" and a value from take().
class ArgumentWalker {
 public:
  ArgumentWalker(int argc, char** argv) : args_(argv + 1, argv + argc) {}
  // Moves to the next argument; false at the end.
  bool next() {
    if (++i_ >= args_.size()) return false;
    name_ = args_[i_];
    inline_.reset();
    const size_t eq = name_.rfind("--", 0) == 0 ? name_.find('=') : std::string::npos;
    if (eq != std::string::npos) {
      inline_ = name_.substr(eq + 1);
      name_ = name_.substr(0, eq);
    }
    return true;
  }
  const std::string& name() const { return name_; }
  const std::string& raw() const { return args_[i_]; }
  // The option's value, inline or the following argument.
  bool take(std::string& out) {
    if (inline_) return out = *inline_, true;
    if (i_ + 1 >= args_.size()) return false;
    out = args_[++i_];
    return true;
  }
  std::function<bool(std::string&)> taker() {
    return [this](std::string& out) { return take(out); };
  }

 private:
  std::vector<std::string> args_;
  size_t i_ = size_t(-1);
  std::string name_;
  std::optional<std::string> inline_;
};

enum class Parsed { kNotMine, kDone, kError };

// Parses `arg` if it is a lowering option (--mode, --ommx-set,
// --ommx-binding, --registry-address, --target-env, spirv-val's layout
// flags, --skip-validation, --print-stats); `take` fetches its value. On kError, `error` says why.
inline Parsed parseLoweringOption(const std::string& arg,
                                  const std::function<bool(std::string&)>& take,
                                  LoweringOptions& options, bool& printStats, std::string& error) {
  std::string v;
  if (arg == "--mode") {
    if (!take(v)) return error = "--mode needs auto, ext or khr", Parsed::kError;
    if (v == "auto")
      options.semantics = MicromapSemantics::kAuto;
    else if (v == "ext")
      options.semantics = MicromapSemantics::kExt;
    else if (v == "khr")
      options.semantics = MicromapSemantics::kKhr;
    else
      return error = "--mode: unknown value '" + v + "' (expected auto, ext or khr)",
             Parsed::kError;
    return Parsed::kDone;
  }
  if (arg == "--ommx-set" || arg == "--ommx-binding") {
    if (!take(v) || v.empty() || v.size() > 9 ||
        v.find_first_not_of("0123456789") != std::string::npos)
      return error = arg + ": expected a non-negative integer", Parsed::kError;
    auto* table = std::get_if<TableBackend>(&options.backend);
    if (!table)
      return error = arg +
                     ": --registry-address selects layer mode, which binds no table "
                     "buffer; give one or the other",
             Parsed::kError;
    (arg == "--ommx-set" ? table->set : table->binding) = uint32_t(std::stoul(v));
    return Parsed::kDone;
  }
  if (arg == "--registry-address") {
    // Layer mode, for inspecting what the layer hands the driver.
    size_t end = 0;
    unsigned long long address = 0;
    try {
      if (take(v)) address = std::stoull(v, &end, 0);
    } catch (const std::exception&) {
      end = 0;
    }
    if (end == 0 || end != v.size())
      return error = "--registry-address: expected an integer (0x... for hex)", Parsed::kError;
    if (const auto* table = std::get_if<TableBackend>(&options.backend);
        table && (table->set || table->binding))
      return error =
                 "--registry-address: layer mode binds no table buffer, so it takes no "
                 "--ommx-set or --ommx-binding; give one or the other",
             Parsed::kError;
    options.backend = RegistryBackend{address};
    return Parsed::kDone;
  }
  if (arg == "--target-env") {
    if (!take(v))
      return error = "--target-env needs auto, vulkan1.1, vulkan1.2 or vulkan1.3", Parsed::kError;
    TargetEnv& env = options.validation.targetEnv;
    if (v == "auto")
      env = TargetEnv::kAuto;
    else if (v == "vulkan1.1")
      env = TargetEnv::kVulkan1_1;
    else if (v == "vulkan1.2")
      env = TargetEnv::kVulkan1_2;
    else if (v == "vulkan1.3")
      env = TargetEnv::kVulkan1_3;
    else
      return error = "--target-env: unsupported '" + v +
                     "' (expected auto, vulkan1.1, vulkan1.2 or vulkan1.3)",
             Parsed::kError;
    return Parsed::kDone;
  }
  // spirv-val's flags, by the same names.
  static const std::pair<const char*, bool ValidationOptions::*> kValidatorFlags[] = {
      {"--relax-block-layout", &ValidationOptions::relaxBlockLayout},
      {"--uniform-buffer-standard-layout", &ValidationOptions::uniformBufferStandardLayout},
      {"--scalar-block-layout", &ValidationOptions::scalarBlockLayout},
      {"--workgroup-scalar-block-layout", &ValidationOptions::workgroupScalarBlockLayout},
      {"--skip-block-layout", &ValidationOptions::skipBlockLayout},
      {"--allow-localsizeid", &ValidationOptions::allowLocalSizeId},
      {"--relax-logical-pointer", &ValidationOptions::relaxLogicalPointer},
  };
  for (const auto& [name, field] : kValidatorFlags)
    if (arg == name) return options.validation.*field = true, Parsed::kDone;
  if (arg == "--skip-validation") return options.validation.validate = false, Parsed::kDone;
  if (arg == "--print-stats") return printStats = true, Parsed::kDone;
  return Parsed::kNotMine;
}

// Each note of a lowering that succeeded, on stderr.
inline void printNotes(const char* tool, const std::vector<std::string>& notes) {
  for (const std::string& note : notes) std::fprintf(stderr, "%s: note: %s\n", tool, note.c_str());
}

inline void printLoweringStats(const char* tool, const LoweringStats& s) {
  std::fprintf(stderr,
               "%s: semantics %s; %u ray-query objects, %u initialize, %u proceed (%u as loop "
               "conditions), %u other sites rewritten; %u extension declarations removed; ",
               tool, toString(s.semantics), s.rayQueryObjects, s.initializeSites, s.proceedSites,
               s.fusedProceedSites, s.otherSites, s.declarationsRemoved);
  if (std::holds_alternative<RegistryBackend>(s.backend))
    std::fprintf(stderr, "layer mode, %u custom-index reads rewritten\n", s.customIndexSites);
  else if (const auto& table = std::get<TableBinding>(s.backend); s.tableBound)
    std::fprintf(stderr, "table buffer at set %u binding %u\n", table.set, table.binding);
  else
    std::fprintf(stderr, "no table buffer needed\n");
}

}  // namespace ommx::cli
