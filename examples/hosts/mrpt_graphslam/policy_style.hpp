// SPDX-License-Identifier: BSD-3-Clause
// How the MRPT host's pictures show each memory policy: one colour and one title per policy name,
// shared by the host's own --svg map and regionmem-mrpt-picture's side-by-side figure.
#pragma once

#include <string>
#include <string_view>

namespace mrpt_host {

/// The colour ("#rrggbb") of a policy's closures: region red, rtabmap blue, unbounded green,
/// anything else grey.
inline const char* policy_colour(std::string_view policy) {
  if (policy == "region") return "#d62728";
  if (policy == "rtabmap") return "#1f77b4";
  if (policy == "unbounded") return "#2ca02c";
  return "#7f7f7f";
}

/// A reader's name for a policy ("region policy (regionmem)", "RTAB-Map's policy", "unbounded
/// memory"; any other name as it is).
inline std::string policy_title(std::string_view policy) {
  if (policy == "region") return "region policy (regionmem)";
  if (policy == "rtabmap") return "RTAB-Map's policy";
  if (policy == "unbounded") return "unbounded memory";
  return std::string(policy);
}

}  // namespace mrpt_host
