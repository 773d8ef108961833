// SPDX-License-Identifier: BSD-3-Clause
// How the MRPT host's pictures show each memory policy: one colour and one title per policy name,
// shared by the host's own --svg map and regionmem-mrpt-picture's side-by-side figure.
#pragma once

#include <string>
#include <string_view>

#include "regionmem/memory/registry.hpp"

namespace mrpt_host {

/// The colour ("#rrggbb") of a policy's closures: region red, rtabmap blue, unbounded green,
/// anything else grey.
inline const char* policy_colour(std::string_view policy) {
  using namespace regionmem::memory;
  if (policy == policy_name<RegionPolicy>()) return "#d62728";
  if (policy == policy_name<RtabmapPolicy>()) return "#1f77b4";
  if (policy == policy_name<UnboundedPolicy>()) return "#2ca02c";
  return "#7f7f7f";
}

/// A reader's name for a policy ("region policy (regionmem)", "RTAB-Map's policy", "unbounded
/// memory"; any other name as it is).
inline std::string policy_title(std::string_view policy) {
  using namespace regionmem::memory;
  if (policy == policy_name<RegionPolicy>()) return "region policy (regionmem)";
  if (policy == policy_name<RtabmapPolicy>()) return "RTAB-Map's policy";
  if (policy == policy_name<UnboundedPolicy>()) return "unbounded memory";
  return std::string(policy);
}

}  // namespace mrpt_host
