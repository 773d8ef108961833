// SPDX-License-Identifier: BSD-3-Clause
// libFuzzer target: io::parse_json + io::graph_from_json for PoseNode2d and for a PoseNode with a
// float descriptor. An accepted document must save and reload to the same graph (nodes in order,
// positions, headings, stamps, descriptors, links with kinds). The same bytes also go through the
// streaming reader load_graph uses (io/detail/json_stream.hpp) on the raw text, which nlohmann never
// sees there: whatever it accepts must be finite and round-trip too, and when both accept they must
// give the same graph; a document nlohmann's path accepts must be accepted by the streaming one.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <type_traits>

#include <Eigen/Core>
#include <regionmem/io/json.hpp>

#include "fuzz_check.hpp"

namespace {

template <class Node>
void same(const regionmem::MapGraph<Node>& a, const regionmem::MapGraph<Node>& b) {
  FUZZ_CHECK(a.size() == b.size() && a.link_count() == b.link_count());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const auto& x = a.nodes()[i];
    const auto& y = b.nodes()[i];
    FUZZ_CHECK(x.id == y.id && x.position == y.position && x.heading == y.heading && x.stamp == y.stamp);
    if constexpr (!std::is_same_v<std::remove_cvref_t<decltype(x.descriptor)>, regionmem::no_descriptor>)
      FUZZ_CHECK(x.descriptor.size() == y.descriptor.size() && x.descriptor == y.descriptor);
  }
  FUZZ_CHECK(a.links() == b.links());
}

template <class Node>
void finite_and_round_trips(const regionmem::MapGraph<Node>& g) {
  namespace io = regionmem::io;
  for (const auto& n : g.nodes()) {
    FUZZ_CHECK(n.position.allFinite() && std::isfinite(n.heading) && std::isfinite(n.stamp));
    if constexpr (!std::is_same_v<std::remove_cvref_t<decltype(n.descriptor)>, regionmem::no_descriptor>)
      FUZZ_CHECK(n.descriptor.allFinite());  // e.g. 1e39 must not become an infinite float
  }
  const std::string saved = io::graph_to_json(g).dump();
  regionmem::MapGraph<Node> back;
  FUZZ_CHECK(regionmem_fuzz::accepts([&] { back = io::graph_from_json<Node>(io::parse_json(saved, "<saved>")); }));
  same(g, back);
}

template <class Node>
void one(const std::string& text) {
  namespace io = regionmem::io;
  regionmem::MapGraph<Node> g, streamed;
  const bool tree = regionmem_fuzz::accepts([&] { g = io::graph_from_json<Node>(io::parse_json(text, "<fuzz>")); });
  const bool stream = regionmem_fuzz::accepts([&] {
    io::detail::JsonReader in(text, "<fuzz>");
    const io::detail::JsonPlace doc = in.index(1);
    streamed = io::detail::read_graph<Node>(in, doc);
  });
  if (tree) FUZZ_CHECK(stream);
  if (tree) finite_and_round_trips(g);
  if (stream) finite_and_round_trips(streamed);
  if (tree && stream) same(g, streamed);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  one<regionmem::PoseNode2d>(text);
  one<regionmem::PoseNode<Eigen::Vector2d, Eigen::VectorXf>>(text);
  return 0;
}
