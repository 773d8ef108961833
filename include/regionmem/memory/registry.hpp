// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the one list of the shipped memory policies, by name — what every program, binding
// and dispatcher that takes a policy name iterates (the replay, the Python module, the MRPT host,
// the benchmarks). A new policy is one line in `policies` below plus its own composition in
// memory/policies.hpp; nothing else lists policy names.
//
//   memory::policy_name<RegionPolicy>()        -> "region"
//   memory::with_policy("rtabmap", f)          -> f(std::type_identity<RtabmapPolicy>{})
//   memory::variant_over_policies<T>           -> std::variant<T<RegionPolicy>, T<RtabmapPolicy>, ...>
//   memory::for_each_policy(f)                 -> f(NamedPolicy<P>) for every entry, in order
//   memory::policy_names()                     -> {"region", "rtabmap", "proximity", "unbounded"}
//
// Errors: with_policy / policy_index throw invalid_argument naming the unknown name and the known
// ones. Complexity: O(number of policies) per lookup, no allocation but the error message.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>
#include <tuple>
#include <type_traits>
#include <utility>
#include <variant>
#include <vector>

#include "regionmem/core/error.hpp"
#include "regionmem/memory/policies.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace memory {

/// A policy with its name (the command-line and report name) and a one-line label.
template <class Policy>
struct NamedPolicy {
  std::string_view name;
  std::string_view label;
  using type = Policy;
};

/// The shipped policies, in the order programs list them.
inline constexpr std::tuple policies{
    NamedPolicy<RegionPolicy>{"region", "the paper's Algorithm 1: retrieval and eviction by predicted region"},
    NamedPolicy<RtabmapPolicy>{"rtabmap", "RTAB-Map's memory management, as read in its sources"},
    NamedPolicy<ProximityPolicy>{"proximity",
                                 "RTAB-Map's rules with retrieval by position (needs a global position; not RTAB-Map)"},
    NamedPolicy<UnboundedPolicy>{"unbounded", "nothing leaves WM: the recall and cost ceiling"}};

inline constexpr std::size_t policy_count = std::tuple_size_v<std::remove_cv_t<decltype(policies)>>;

/// The type of `policies` (the default registry argument).
using Policies = std::remove_cv_t<decltype(policies)>;

/// f(entry) for every entry of `registry` (default: `policies`), in order. Every function below
/// takes the registry as its last argument, so that a host or a test can list its own policy
/// after the shipped ones: `std::tuple_cat(memory::policies, std::tuple{NamedPolicy<Mine>{"mine", "..."}})`.
template <class F, class Registry = Policies>
constexpr void for_each_policy(F&& f, const Registry& registry = policies) {
  std::apply([&](const auto&... p) { (f(p), ...); }, registry);
}

/// The registered name of Policy; invalid_argument when Policy is not registered (a compile
/// error where the call is a constant expression).
template <class Policy>
[[nodiscard]] constexpr std::string_view policy_name() {
  std::string_view out;
  bool found = false;
  for_each_policy([&](const auto& p) {
    if constexpr (std::is_same_v<typename std::remove_cvref_t<decltype(p)>::type, Policy>) {
      out = p.name;
      found = true;
    }
  });
  if (!found) throw invalid_argument("policy_name: the policy is not in memory::policies");
  return out;
}

/// Every registered name, in order.
template <class Registry = Policies>
[[nodiscard]] std::vector<std::string> policy_names(const Registry& registry = policies) {
  std::vector<std::string> out;
  for_each_policy([&](const auto& p) { out.emplace_back(p.name); }, registry);
  return out;
}

/// "region, rtabmap, proximity or unbounded" (for messages; `sep` between all but the last two).
template <class Registry = Policies>
[[nodiscard]] std::string policy_names_text(const Registry& registry = policies, std::string_view sep = ", ",
                                            std::string_view last = " or ") {
  const auto names = policy_names(registry);
  std::string out;
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (i > 0) out += i + 1 == names.size() ? last : sep;
    out += names[i];
  }
  return out;
}

/// Whether `name` is a registered policy.
template <class Registry = Policies>
[[nodiscard]] bool is_policy_name(std::string_view name, const Registry& registry = policies) {
  bool found = false;
  for_each_policy([&](const auto& p) { found = found || p.name == name; }, registry);
  return found;
}

/// Position of `name` in `registry`; invalid_argument for an unknown name.
template <class Registry = Policies>
[[nodiscard]] std::size_t policy_index(std::string_view name, const Registry& registry = policies) {
  constexpr std::size_t count = std::tuple_size_v<Registry>;
  std::size_t i = 0, at = count;
  for_each_policy(
      [&](const auto& p) {
        if (p.name == name) at = i;
        ++i;
      },
      registry);
  if (at == count)
    throw invalid_argument("unknown policy '" + std::string(name) + "' (expected " + policy_names_text(registry) + ")");
  return at;
}

/// Calls f(std::type_identity<Policy>{}) for the policy named `name` (a result leaves through
/// f's captures); invalid_argument for an unknown name, before f runs.
template <class F, class Registry = Policies>
void with_policy(std::string_view name, F&& f, const Registry& registry = policies) {
  const std::size_t at = policy_index(name, registry);
  std::size_t i = 0;
  for_each_policy(
      [&](const auto& p) {
        if (i++ == at) f(std::type_identity<typename std::remove_cvref_t<decltype(p)>::type>{});
      },
      registry);
}

/// std::variant<T<P>...> over the registered policies P, in order (e.g. a RegionMemory for each).
template <template <class> class T>
using variant_over_policies = decltype(std::apply(
    [](const auto&... p) { return std::variant<T<typename std::remove_cvref_t<decltype(p)>::type>...>{}; }, policies));

}  // namespace memory
REGIONMEM_END_NAMESPACE
