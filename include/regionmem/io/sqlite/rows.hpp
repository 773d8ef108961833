// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the row codecs of the SQLite store (io/sqlite_store.hpp has the layout): a node's
// body (NodeCodec), a node row's columns and checksum (NodeRow), the link and meta checksums, and
// the meta rows "parameters", "step" (the small per-step header) and "ema" (bytes). Each encoder
// has its decoder beside it; a decoder throws format_error saying what is wrong, without the
// row's name (the store prefixes it). The predictor and its condition statistics are written by
// the predictor's own serialiser (io/predict_json.hpp), not here. No SQLite call is made here.
// Bytes are native-endian: a store is not portable across byte orders (the JSON export is).
#pragma once

#include <cstdint>
#include <cstring>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/session_state.hpp"
#include "regionmem/memory/state.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace io::sqlite {

/// The row checksum (catches bit rot SQLite itself does not check): FNV-1a's step over 32-bit
/// words instead of bytes (4x fewer multiplications; each step is a bijection of the hash, so
/// any change confined to one word always changes the result).
class Fnv32 {
 public:
  void add(const void* p, std::size_t n) noexcept {
    const auto* b = static_cast<const unsigned char*>(p);
    std::size_t i = 0;
    for (; i + 4 <= n; i += 4) {
      std::uint32_t w;
      std::memcpy(&w, b + i, 4);
      h_ = (h_ ^ w) * 16777619u;
    }
    for (; i < n; ++i) h_ = (h_ ^ b[i]) * 16777619u;
  }
  void add(std::int64_t v) noexcept {
    const auto u = static_cast<std::uint64_t>(v);
    h_ = (h_ ^ static_cast<std::uint32_t>(u)) * 16777619u;
    h_ = (h_ ^ static_cast<std::uint32_t>(u >> 32)) * 16777619u;
  }
  /// As a signed 32-bit value (SQLite stores it in 4 bytes, an unsigned one would take 6).
  [[nodiscard]] std::int64_t value() const noexcept { return static_cast<std::int32_t>(h_); }

 private:
  std::uint32_t h_ = 2166136261u;
};

[[nodiscard]] inline std::int64_t meta_crc(std::string_view key, std::string_view value) noexcept {
  Fnv32 h;
  h.add(key.data(), key.size());
  h.add(value.data(), value.size());
  return h.value();
}
[[nodiscard]] inline std::int64_t link_crc(std::int64_t seq, std::int64_t a, std::int64_t b,
                                           std::int64_t kind) noexcept {
  Fnv32 h;
  h.add(seq);
  h.add(a);
  h.add(b);
  h.add(kind);
  return h.value();
}

// ----- node bodies

template <class T>
inline void put_raw(std::string& out, const T& v) {
  out.append(reinterpret_cast<const char*>(&v), sizeof v);
}
template <class P>
constexpr std::size_t position_bytes = sizeof(typename P::Scalar) * static_cast<std::size_t>(P::RowsAtCompileTime);
template <class P>
std::string position_layout() {
  return std::to_string(P::RowsAtCompileTime) + "x" + (std::is_same_v<typename P::Scalar, float> ? "f32" : "f64");
}

/// A node's row body: the shipped node types as fixed-layout native-endian bytes (PointNode: the
/// position's scalars; PoseNode: position, heading, stamp, then a float-vector descriptor's
/// scalars, or a host descriptor's JSON as MessagePack); a host node type as its JSON (its own
/// to_json) in MessagePack. The id is the row's id column (host types: also in the body).
template <class N>
struct NodeCodec {
  static std::string layout() { return "host-json-msgpack"; }
  static void encode(const N& n, std::string& out) {
    nlohmann::json j;
    node_to_json(j, n);
    out.clear();
    nlohmann::json::to_msgpack(j, nlohmann::detail::output_adapter<char>(out));
  }
  /// Decodes into n; throws format_error (what without the row's name) or a json exception.
  static void decode(std::string_view b, std::int64_t, N& n) {
    node_from_json(nlohmann::json::from_msgpack(b.begin(), b.end()), n, "body");
  }
};
template <Position P, NodeIdType Id>
struct NodeCodec<PointNode<P, Id>> {
  using N = PointNode<P, Id>;
  static std::string layout() { return "point:" + position_layout<P>(); }
  static void encode(const N& n, std::string& out) {
    out.assign(reinterpret_cast<const char*>(n.position.data()), position_bytes<P>);
  }
  static void decode(std::string_view b, std::int64_t id, N& n) {
    if (b.size() != position_bytes<P>)
      throw format_error("body: " + std::to_string(b.size()) + " bytes, expected " + std::to_string(position_bytes<P>));
    n.id = static_cast<Id>(id);
    std::memcpy(n.position.data(), b.data(), position_bytes<P>);
  }
};
template <Position P, class D, NodeIdType Id>
struct NodeCodec<PoseNode<P, D, Id>> {
  using N = PoseNode<P, D, Id>;
  static constexpr std::size_t fixed = position_bytes<P> + 2 * sizeof(double);
  static std::string layout() {
    std::string d = "none";
    if constexpr (io::detail::is_float_vector_v<D>)
      d = sizeof(std::remove_cvref_t<decltype(std::declval<const D&>()[0])>) == 4 ? "f32" : "f64";
    else if constexpr (!std::is_same_v<D, no_descriptor>)
      d = "json-msgpack";
    return "pose:" + position_layout<P>() + "+heading+stamp,descriptor:" + d;
  }
  static void encode(const N& n, std::string& out) {
    out.assign(reinterpret_cast<const char*>(n.position.data()), position_bytes<P>);
    put_raw(out, n.heading);
    put_raw(out, n.stamp);
    if constexpr (io::detail::is_float_vector_v<D>) {
      using S = std::remove_cvref_t<decltype(n.descriptor[0])>;
      if (n.descriptor.size() > 0)
        out.append(reinterpret_cast<const char*>(n.descriptor.data()),
                   sizeof(S) * static_cast<std::size_t>(n.descriptor.size()));
    } else if constexpr (!std::is_same_v<D, no_descriptor>) {
      nlohmann::json::to_msgpack(nlohmann::json(n.descriptor), nlohmann::detail::output_adapter<char>(out));
    }
  }
  static void decode(std::string_view b, std::int64_t id, N& n) {
    if (b.size() < fixed || (std::is_same_v<D, no_descriptor> && b.size() != fixed))
      throw format_error("body: " + std::to_string(b.size()) + " bytes, expected " +
                         (std::is_same_v<D, no_descriptor> ? "" : "at least ") + std::to_string(fixed));
    n.id = static_cast<Id>(id);
    std::memcpy(n.position.data(), b.data(), position_bytes<P>);
    std::memcpy(&n.heading, b.data() + position_bytes<P>, sizeof(double));
    std::memcpy(&n.stamp, b.data() + position_bytes<P> + sizeof(double), sizeof(double));
    const std::string_view rest = b.substr(fixed);
    if constexpr (io::detail::is_float_vector_v<D>) {
      using S = std::remove_cvref_t<decltype(n.descriptor[0])>;
      if (rest.size() % sizeof(S) != 0) throw format_error("body: the descriptor is not a whole number of scalars");
      n.descriptor.resize(static_cast<decltype(n.descriptor.size())>(rest.size() / sizeof(S)));
      if (!rest.empty()) std::memcpy(n.descriptor.data(), rest.data(), rest.size());
    } else if constexpr (!std::is_same_v<D, no_descriptor>) {
      n.descriptor = nlohmann::json::from_msgpack(rest.begin(), rest.end()).template get<D>();
    }
  }
};

// ----- node rows

/// One node's memory columns (place -1: the memory does not know it).
struct MemoryRow {
  int place = -1;
  RegionId region = no_region;
  int weight = 0;
  std::uint64_t entered = 0;
  friend bool operator==(const MemoryRow&, const MemoryRow&) = default;
};

/// The memory columns of node v of memory `mem` (a memory::WorkingMemory).
template <class Memory, class Id>
[[nodiscard]] MemoryRow memory_row(const Memory& mem, Id v) {
  MemoryRow r;
  if (!mem.state().knows(v)) return r;
  const auto p = mem.place_of(v);
  r.place = static_cast<int>(p);
  r.region = mem.region_of(v);
  r.weight = mem.weight_of(v);
  if (p == memory::Place::wm) r.entered = mem.state().entered_wm_at(v);
  return r;
}

/// A node row: gseq (graph index), id, body, then the columns 3..9 cseq, region, known (the
/// clusterer's: order clustered, region, counted links; NULL for a node it does not hold) and
/// place, mregion, weight, entered (the memory's; NULL for a node it does not know; entered only
/// for a WM node), then the checksum over them as stored (crc()).
struct NodeRow {
  std::int64_t gseq = 0, id = 0;
  std::string_view body;
  std::optional<std::int64_t> col[7];
  [[nodiscard]] bool is_null(int c) const { return !col[c - 3].has_value(); }
  [[nodiscard]] std::int64_t integer(int c) const { return c == 0 ? gseq : c == 1 ? id : *col[c - 3]; }
  [[nodiscard]] std::string_view bytes(int) const { return body; }
  /// The checksum (NULL hashed as a marker).
  [[nodiscard]] std::int64_t crc() const {
    Fnv32 h;
    h.add(gseq);
    h.add(id);
    h.add(body.data(), body.size());
    for (const auto& c : col) {
      if (c)
        h.add(*c);
      else
        h.add("N", 1);
    }
    return h.value();
  }

  /// The row of node v of rm (a RegionMemory); the body is encoded into `body`, which the row
  /// then views.
  template <class RM>
  [[nodiscard]] static NodeRow of(const RM& rm, typename RM::id_type v, std::string& body) {
    const auto& g = rm.graph();
    const auto& c = rm.clusterer();
    NodeRow r;
    r.gseq = static_cast<std::int64_t>(g.index_of(v));
    r.id = static_cast<std::int64_t>(v);
    NodeCodec<typename RM::node_type>::encode(g.node(v), body);
    r.body = body;
    if (c.contains(v)) {
      r.col[0] = static_cast<std::int64_t>(c.clustered_index(v));
      r.col[1] = static_cast<std::int64_t>(c.region_of(v));
      r.col[2] = static_cast<std::int64_t>(c.known_links(v));
    }
    const auto m = memory_row(rm.memory(), v);
    if (m.place >= 0) {
      r.col[3] = m.place;
      r.col[4] = m.region == no_region ? std::nullopt : std::optional<std::int64_t>(m.region);
      r.col[5] = m.weight;
      if (m.place == static_cast<int>(memory::Place::wm)) r.col[6] = static_cast<std::int64_t>(m.entered);
    }
    return r;
  }

  /// The clustering columns as (cseq, entry); none for a node the clusterer does not hold.
  /// format_error for a partial or out-of-range set.
  template <class Id>
  [[nodiscard]] std::optional<std::pair<std::int64_t, typename clustering::ScatteringState<Id>::NodeEntry>> clustering(
      Id node) const {
    const auto cs = col[0];
    if (!cs) return std::nullopt;
    const auto cr = col[1], k = col[2];
    if (!cr || !k || *cr < 0 || *cr >= no_region || *k < 0 || *k > std::numeric_limits<std::uint32_t>::max())
      throw format_error("bad clustering columns");
    return std::pair{*cs, typename clustering::ScatteringState<Id>::NodeEntry{node, static_cast<RegionId>(*cr),
                                                                              static_cast<std::uint32_t>(*k)}};
  }

  /// The memory columns as a snapshot node; none for a node the memory does not know.
  /// format_error for a bad place, region or weight, or an entry step on a non-WM node (or none on
  /// a WM node).
  template <class Id>
  [[nodiscard]] std::optional<typename memory::MemorySnapshot<Id>::Node> memory(Id node) const {
    const auto p = col[3];
    if (!p) return std::nullopt;
    typename memory::MemorySnapshot<Id>::Node m{};
    m.id = node;
    if (*p < 0 || *p > 2) throw format_error("bad memory place " + std::to_string(*p));
    m.place = static_cast<memory::Place>(*p);
    const auto mr = col[4];
    if (mr && (*mr < 0 || *mr >= no_region)) throw format_error("bad memory region");
    m.region = mr ? static_cast<RegionId>(*mr) : no_region;
    if (!col[5]) throw format_error("no weight");
    const auto w = *col[5];
    if (w < 0 || w > std::numeric_limits<int>::max()) throw format_error("bad weight");
    m.weight = static_cast<int>(w);
    const auto e = col[6];
    if (e.has_value() != (m.place == memory::Place::wm) || (e && *e < 0))
      throw format_error("a WM node has an entry step, other nodes have none");
    m.entered = e ? static_cast<std::uint64_t>(*e) : 0;
    return m;
  }
};

// ----- meta rows

/// "parameters": the parts that do not change after construction (written with the whole state).
[[nodiscard]] inline nlohmann::json parameters_to_json(const clustering::ScatteringParams& c,
                                                       const memory::MemoryParams& m) {
  nlohmann::json j{{"clustering", scattering_params_to_json(c)},
                   {"memory", {{"capacity", m.capacity}, {"stm_size", m.stm_size}, {"grid_cell", m.grid_cell}}}};
  if (m.max_loads != memory::MemoryParams::uncapped) j["memory"]["max_loads"] = m.max_loads;  // absent: uncapped
  return j;
}
/// Reads "parameters" (json exceptions for missing or mistyped fields; validated).
inline void parameters_from_json(const nlohmann::json& j, clustering::ScatteringParams& c, memory::MemoryParams& m) {
  c = scattering_params_from_json(j.at("clustering"));
  const auto& mp = j.at("memory");
  m.capacity = mp.at("capacity").template get<std::size_t>();
  m.stm_size = mp.at("stm_size").template get<std::size_t>();
  m.grid_cell = mp.at("grid_cell").template get<double>();
  if (mp.contains("max_loads")) {  // absent: uncapped
    if (!mp.at("max_loads").is_number_unsigned())
      throw format_error("parameters.memory.max_loads: expected an unsigned integer");
    m.max_loads = mp.at("max_loads").template get<std::size_t>();
  }
  m.validate();
}

/// "step": the small per-step header — counts, clusterer counters, memory clock / STM / last loop
/// closure, whether the next keyframe continues the chain — as a compact JSON object written by
/// hand into `t` (it is rewritten every step; the double as its bits). `steps`: this commit's count.
template <class RM>
void step_to_text(const RM& rm, std::int64_t links, std::int64_t steps, std::string& t) {
  const auto& c = rm.clusterer();
  const auto& st = rm.memory().state();
  const double sum = c.link_length_sum();
  std::int64_t bits = 0;
  std::memcpy(&bits, &sum, sizeof bits);
  t.clear();
  auto field = [&t](const char* key, auto v) {
    t += t.empty() ? "{\"" : ",\"";
    t += key;
    t += "\":";
    t += std::to_string(v);
  };
  field("nodes", rm.graph().live_count());
  field("links", links);
  field("steps", steps);
  field("next_region", c.next_region());
  field("link_count", c.link_count());
  field("link_length_sum_bits", bits);
  field("clock", st.clock());
  field("chained", rm.previous_keyframe() ? 1 : 0);  // 0: start_session() since the last keyframe
  if (c.next_region() > c.region_count()) {          // regions a removal emptied (none without removals)
    const auto retired = c.retired_regions();
    t += ",\"retired_regions\":[";
    for (std::size_t k = 0; k < retired.size(); ++k) t += (k > 0 ? "," : "") + std::to_string(retired[k]);
    t += ']';
  }
  t += ",\"stm\":[";
  bool first = true;
  for (const auto v : rm.memory().stm_nodes()) {
    if (!first) t += ',';
    first = false;
    t += std::to_string(v);
  }
  t += "],\"last_loop_closure\":";
  const auto llc = st.last_loop_closure();
  t += llc ? std::to_string(*llc) : std::string("null");
  t += '}';
}
/// The counts of a "step" row.
struct StepCounts {
  std::int64_t nodes = 0, links = 0, steps = 0;
};
[[nodiscard]] inline StepCounts step_counts(const nlohmann::json& j) {
  StepCounts c{j.at("nodes").template get<std::int64_t>(), j.at("links").template get<std::int64_t>(),
               j.at("steps").template get<std::int64_t>()};
  if (c.nodes < 0) throw format_error("negative node count");
  return c;
}
/// Reads the clusterer counters and the memory's clock / STM / last loop closure of a "step" row
/// (json exceptions for missing or mistyped fields). Returns whether the chain continues.
template <class Id>
bool step_from_json(const nlohmann::json& j, clustering::ScatteringState<Id>& cst, memory::MemorySnapshot<Id>& snap) {
  cst.next_region = j.at("next_region").template get<RegionId>();
  cst.link_count = j.at("link_count").template get<std::size_t>();
  cst.retired_regions = j.value("retired_regions", std::vector<RegionId>{});  // regions a removal emptied
  const auto bits = j.at("link_length_sum_bits").template get<std::int64_t>();
  std::memcpy(&cst.link_length_sum, &bits, sizeof bits);
  snap.clock = j.at("clock").template get<std::uint64_t>();
  snap.stm = j.at("stm").template get<std::vector<Id>>();
  if (!j.at("last_loop_closure").is_null()) snap.last_loop_closure = j.at("last_loop_closure").template get<Id>();
  return j.at("chained").template get<int>() != 0;
}

/// "ema" as bytes: alpha (float), then (region uint32, score float) pairs; rewritten each step.
inline void ema_to_bytes(float alpha, const std::vector<ScoredRegion>& scores, std::string& t) {
  t.clear();
  put_raw(t, alpha);
  for (const auto& r : scores) {
    put_raw(t, static_cast<std::uint32_t>(r.region));
    put_raw(t, r.score);
  }
}
/// Reads what ema_to_bytes wrote (format_error for a damaged length or a bad alpha / score).
[[nodiscard]] inline predict::EmaFilter ema_from_bytes(std::string_view b) {
  if (b.size() < sizeof(float) || (b.size() - sizeof(float)) % 8 != 0)
    throw format_error("meta 'ema': " + std::to_string(b.size()) + " bytes (damaged)");
  float alpha = 0;
  std::memcpy(&alpha, b.data(), sizeof alpha);
  std::vector<ScoredRegion> v((b.size() - sizeof(float)) / 8);
  for (std::size_t k = 0; k < v.size(); ++k) {
    std::uint32_t r = 0;
    std::memcpy(&r, b.data() + sizeof(float) + 8 * k, 4);
    std::memcpy(&v[k].score, b.data() + sizeof(float) + 8 * k + 4, 4);
    v[k].region = static_cast<RegionId>(r);
  }
  return ema_from_state(alpha, v);
}

}  // namespace io::sqlite
REGIONMEM_END_NAMESPACE
