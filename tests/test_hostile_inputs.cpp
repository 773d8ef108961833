// SPDX-License-Identifier: BSD-3-Clause
// Hostile inputs for every reader and loader, as tables: truncated files, binary garbage, huge
// numbers (1e400, 1e300 where an integer or a float is expected), NaN / inf, wrong column counts,
// CRLF line ends, unsorted or duplicate timestamps, empty files and sessions, descriptors of the
// wrong dimension, ids that overflow. Every row names the reader, the hostile class and the input;
// it must throw the stated member of the regionmem::error family with a message that names the
// problem (and the line, for text). CRLF is accepted by every reader with a result identical to
// the LF file (io/detail/text.hpp get_line; JSON treats \r as whitespace).
#include <catch2/catch.hpp>

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <vector>

#include "fuzz/fuzz_context.hpp"
#include "regionmem/eval/appearance.hpp"
#include "regionmem/eval/large_world.hpp"
#include "regionmem/eval/pose_index.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/descriptors.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/memory_json.hpp"
#include "regionmem/io/predict_json.hpp"
#include "regionmem/io/session_state.hpp"
#include "regionmem/io/trajectory.hpp"
#include "regionmem/memory/policies.hpp"
#include "regionmem/memory/working_memory.hpp"

using namespace regionmem;
using namespace std::string_literals;
namespace fs = std::filesystem;

namespace {

/// One hostile input for a text reader: the class of hostility, the bytes, and what the message
/// must contain besides "<source>:<line>:".
struct TextRow {
  const char* hostile;
  std::string input;
  std::size_t line;
  const char* says;
};

using TextReader = std::function<void(std::istream&, const std::string&)>;

void run_text_table(const char* reader, const TextReader& read, const std::vector<TextRow>& rows) {
  for (const auto& r : rows) {
    INFO(reader << " / " << r.hostile << ": " << std::string(r.input).substr(0, 120));
    const std::string where = "t.txt:" + std::to_string(r.line) + ":";
    auto call = [&] {
      std::istringstream in(r.input);
      read(in, "t.txt");
    };
    REQUIRE_THROWS_AS(call(), parse_error);
    REQUIRE_THROWS_WITH(call(), Catch::StartsWith(where) && Catch::Contains(r.says));
  }
}

/// A row for a JSON loader: the loader runs on a document (JSON text, so that numbers beyond
/// every type and NaN can be written) and must throw E with `says` in the message.
struct JsonRow {
  const char* hostile;
  std::string text;
  std::function<void(const std::function<void()>&)> require_type;
  const char* says;
};

template <class E>
JsonRow row(const char* hostile, std::string text, const char* says) {
  return {hostile, std::move(text), [](const std::function<void()>& f) { REQUIRE_THROWS_AS(f(), E); }, says};
}

using JsonLoader = std::function<void(const nlohmann::json&)>;

void run_json_table(const char* loader, const JsonLoader& load, const std::vector<JsonRow>& rows) {
  for (const auto& r : rows) {
    INFO(loader << " / " << r.hostile << ": " << r.text.substr(0, 160));
    auto call = [&] { load(io::parse_json(r.text, "doc.json")); };
    r.require_type(call);
    REQUIRE_THROWS_AS(call(), regionmem::error);
    REQUIRE_THROWS_WITH(call(), Catch::Contains(r.says));
  }
}

/// `j` dumped with the value at JSON pointer `at` replaced by the raw text `raw` (e.g. 1e400, NaN).
std::string with_raw(nlohmann::json j, const std::string& at, const std::string& raw) {
  j[nlohmann::json::json_pointer(at)] = "@RAW@";
  std::string t = j.dump();
  const auto p = t.find("\"@RAW@\"");
  REQUIRE(p != std::string::npos);
  return t.replace(p, 7, raw);
}
/// `j` with the value at `at` replaced by `v`, dumped.
std::string with(nlohmann::json j, const std::string& at, const nlohmann::json& v) {
  j[nlohmann::json::json_pointer(at)] = v;
  return j.dump();
}
std::string without(nlohmann::json j, const std::string& at) {
  const nlohmann::json::json_pointer p(at);
  j[p.parent_pointer()].erase(p.back());
  return j.dump();
}
/// The first half of the document's text, cut inside a value.
std::string truncated(const nlohmann::json& j) {
  const std::string t = j.dump(1);
  return t.substr(0, t.size() / 2);
}
const std::string garbage = "\x7f" "ELF\x02\x01\x01\x00\x00\x00\xff\xfe\x00{\n\x9c\x80["s;

std::string to_crlf(const std::string& s) {
  std::string out;
  for (char c : s) {
    if (c == '\n') out += '\r';
    out += c;
  }
  return out;
}

bool same_trajectory(const io::Trajectory& a, const io::Trajectory& b) {
  if (a.sessions.size() != b.sessions.size()) return false;
  for (std::size_t s = 0; s < a.sessions.size(); ++s) {
    const auto &x = a.sessions[s], &y = b.sessions[s];
    if (x.id != y.id || x.poses.size() != y.poses.size()) return false;
    for (std::size_t i = 0; i < x.poses.size(); ++i)
      if (x.poses[i].stamp != y.poses[i].stamp || x.poses[i].position != y.poses[i].position ||
          x.poses[i].heading != y.poses[i].heading)
        return false;
  }
  return true;
}

const std::string kitti_line = "1 0 0 5 0 1 0 0 0 0 1 3";  // identity rotation, t = (5, 0, 3)
const std::string kitti_ok = kitti_line + "\n" + kitti_line + "\n";
const std::string tum_ok = "# t tx ty tz qx qy qz qw\n0.0 1 2 0 0 0 0 1\n0.5 1.5 2 0 0 0 0.6 0.8\n1.0 2 2 0 0 0 0 1\n";
const std::string loris_ok = "scene: market\nframe: base_odom\nseq: 1\n0.0 1 2 0 0 0 0 1\n1.0 2 2 0 0 0 0 1\nseq: 2\n5.0 1 1 0 0 0 0 1\n";

io::Trajectory kitti(const std::string& s) {
  std::istringstream in(s);
  return io::read_kitti(in, "t.txt");
}
io::Trajectory tum(const std::string& s) {
  std::istringstream in(s);
  return io::read_tum(in, "t.txt");
}
io::Trajectory loris(const std::string& s) {
  std::istringstream in(s);
  return io::read_openloris(in, "t.txt");
}

std::string temp_file(const std::string& name, const std::string& content) {
  const auto p = fs::temp_directory_path() / ("regionmem-hostile-" + std::to_string(::getpid()) + "-" + name);
  std::ofstream(p, std::ios::binary) << content;
  return p.string();
}

// ---- JSON fixtures: a clustered, stepped map (tests/fuzz/fuzz_context.hpp) and models on it ----

using DNode = PoseNode<Eigen::Vector2d, Eigen::VectorXf>;
using DSession = io::SessionState<DNode, predict::CentroidRegionPredictor, memory::RegionPolicy>;

Eigen::VectorXf descriptor_at(const Eigen::Vector2d& p) {
  Eigen::VectorXf d(3);
  d << static_cast<float>(p.x()), static_cast<float>(p.y()), 1.0f;
  return d;
}

/// A small session whose nodes carry 3-d descriptors: 40 nodes, clustered, fitted, smoothed, stepped.
DSession small_session() {
  DSession s;
  s.graph = std::make_unique<DSession::graph_type>();
  clustering::ScatteringParams cp;
  cp.desired_cardinality = 8;
  s.clusterer = std::make_unique<DSession::clusterer_type>(*s.graph, cp);
  memory::MemoryParams mp;
  mp.capacity = 10;
  mp.stm_size = 3;
  s.memory = std::make_unique<DSession::memory_type>(*s.graph, mp);
  for (int i = 0; i < 40; ++i) {
    const double t = 6.283185307179586 * i / 40;
    DNode n;
    n.id = 100 + i;
    n.position = Eigen::Vector2d(20 * std::cos(t), 10 * std::sin(t));
    n.heading = 0.1 * i;
    n.stamp = i;
    n.descriptor = descriptor_at(n.position);
    s.graph->add_node(n);
    if (i > 0) s.graph->add_link(99 + i, 100 + i, LinkKind::odometry);
    const auto ch = s.clusterer->add_node(100 + i);
    std::vector<ScoredRegion> scores;
    if (i == 30) {
      predict::TrainingSet ts;
      for (const auto& e : s.clusterer->state().nodes) {
        const auto& d = s.graph->node(e.id).descriptor;
        ts.add(std::vector<float>(d.data(), d.data() + d.size()), e.region);
      }
      s.predictor.fit(ts);
    }
    if (i >= 30) scores = s.ema.update(s.predictor.predict(predict::descriptor_span(n.descriptor)));
    memory::StepInput<std::int64_t> in(100 + i, ch);
    in.with_scores(scores);
    (void)s.memory->step(in);
  }
  return s;
}

predict::TrainingSet blobs() {
  predict::TrainingSet t;
  for (int i = 0; i < 24; ++i) {
    const float c = static_cast<float>(i % 3);
    t.add(std::vector<float>{c, 1.0f - c, 0.1f * static_cast<float>(i % 5), 1.0f}, static_cast<RegionId>(i % 3));
  }
  return t;
}

}  // namespace

// =================================== text readers ===================================

TEST_CASE("hostile KITTI pose files", "[hostile][trajectory]") {
  const TextReader read = [](std::istream& in, const std::string& src) { (void)io::read_kitti(in, src); };
  run_text_table("read_kitti", read,
                 {{"truncated line", kitti_ok + "1 0 0 5 0 1 0 0 0", 3, "expected 12 columns"},
                  {"truncated number", kitti_ok + "1 0 0 5 0 1 0 0 0 0 1 3e", 3, "'3e' is not a number"},
                  {"binary garbage", garbage, 1, "columns"},
                  {"binary garbage, 12 fields", "\x01 \x02 \x03 \x04 \x05 \x06 \x07 \x08 \x0e \x0f \x10 \x11\n", 1, "is not a number"},
                  {"1e400", "1 0 0 1e400 0 1 0 0 0 0 1 3\n", 1, "'1e400' is out of range"},
                  {"1e300 position", "1 0 0 1e300 0 1 0 0 0 0 1 3\n", 1, "translation '1e300' is out of range"},
                  {"NaN", kitti_ok + "1 0 0 nan 0 1 0 0 0 0 1 3\n", 3, "'nan' is not finite"},
                  {"inf", "1 0 0 5 0 1 0 0 0 0 1 -inf\n", 1, "'-inf' is not finite"},
                  {"11 columns", "1 0 0 5 0 1 0 0 0 0 1\n", 1, "expected 12 columns (row-major 3x4 pose), got 11"},
                  {"13 columns", kitti_line + " 7\n", 1, "got 13"},
                  {"empty file", "", 0, "no poses (empty file)"},
                  {"blank lines only", "\n  \n\r\n", 3, "no poses"},
                  {"CRLF, then a bad line", to_crlf(kitti_ok) + "x\r\n", 3, "expected 12 columns"},
                  {"degenerate rotation", "1 0 0 5 0 1 0 0 0 0 0 3\n", 1, "no ground-plane heading"}});
  SECTION("CRLF line ends give the same trajectory") { REQUIRE(same_trajectory(kitti(to_crlf(kitti_ok)), kitti(kitti_ok))); }
  SECTION("coordinates up to 1e9 m are accepted") {
    REQUIRE(kitti("1 0 0 -1e9 0 1 0 0 0 0 1 1e9\n").sessions[0].poses[0].position == Eigen::Vector2d(-1e9, 1e9));
  }
  SECTION("a missing file is an io_error naming it") {
    REQUIRE_THROWS_AS(io::read_trajectory_file("/nonexistent/00.txt", io::TrajectoryFormat::kitti), io_error);
    REQUIRE_THROWS_WITH(io::read_trajectory_file("/nonexistent/00.txt", io::TrajectoryFormat::kitti),
                        Catch::Contains("/nonexistent/00.txt"));
  }
}

TEST_CASE("hostile TUM trajectory files", "[hostile][trajectory]") {
  const TextReader read = [](std::istream& in, const std::string& src) { (void)io::read_tum(in, src); };
  run_text_table("read_tum", read,
                 {{"truncated line", tum_ok + "1.5 2 2 0 0", 5, "expected 8 columns"},
                  {"binary garbage", garbage, 1, "expected 8 columns"},
                  {"1e400 timestamp", "1e400 1 2 0 0 0 0 1\n", 1, "timestamp '1e400' is out of range"},
                  {"1e300 position", "0 1e300 2 0 0 0 0 1\n", 1, "tx '1e300' is out of range"},
                  {"1e300 quaternion", "0 1 2 0 0 0 1e300 1\n", 1, "quaternion is not of unit norm"},
                  {"NaN", "0 1 2 0 nan 0 0 1\n", 1, "qx 'nan' is not finite"},
                  {"inf timestamp", "inf 1 2 0 0 0 0 1\n", 1, "timestamp 'inf' is not finite"},
                  {"7 columns", "0 1 2 0 0 0 1\n", 1, "got 7"},
                  {"9 columns", "0 1 2 0 0 0 0 1 9\n", 1, "got 9"},
                  {"duplicate timestamp", tum_ok + "1.0 3 2 0 0 0 0 1\n", 5, "timestamp 1.000000 does not increase"},
                  {"unsorted timestamps", tum_ok + "0.7 3 2 0 0 0 0 1\n", 5, "does not increase (previous 1.000000)"},
                  {"empty file", "", 0, "no poses (empty file)"},
                  {"comments only", "# nothing\n", 1, "no poses"},
                  {"non-unit quaternion", "0 1 2 0 0 0 0 2\n", 1, "not of unit norm"}});
  SECTION("CRLF line ends give the same trajectory") { REQUIRE(same_trajectory(tum(to_crlf(tum_ok)), tum(tum_ok))); }
}

TEST_CASE("hostile OpenLORIS ground-truth files", "[hostile][trajectory]") {
  const TextReader read = [](std::istream& in, const std::string& src) { (void)io::read_openloris(in, src); };
  run_text_table("read_openloris", read,
                 {{"truncated after a header", "scene: market\nseq: 1\n", 2, "session 1 (line 2) has no poses"},
                  {"truncated line", loris_ok + "6.0 1 1 0", 8, "expected 8 columns"},
                  {"binary garbage", garbage, 1, "pose before the first 'seq: N' line"},
                  {"1e400", "seq: 1\n0 1e400 2 0 0 0 0 1\n", 2, "tx '1e400' is out of range"},
                  {"1e300 session number", "seq: 1e300\n0 1 2 0 0 0 0 1\n", 1, "session number '1e300' is not an integer"},
                  {"session number overflows", "seq: 99999999999\n0 1 2 0 0 0 0 1\n", 1, "session number '99999999999' overflows"},
                  {"NaN", "seq: 1\n0 1 nan 0 0 0 0 1\n", 2, "ty 'nan' is not finite"},
                  {"wrong column count", "seq: 1\n0 1 2 0 0 0 0\n", 2, "expected 8 columns"},
                  {"duplicate timestamp", "seq: 1\n0 1 2 0 0 0 0 1\n0 1 2 0 0 0 0 1\n", 3, "does not increase"},
                  {"unsorted timestamps", "seq: 1\n2 1 2 0 0 0 0 1\n1 1 2 0 0 0 0 1\n", 3, "does not increase"},
                  {"empty session in the middle", "seq: 1\nseq: 2\n0 1 2 0 0 0 0 1\n", 2, "session 1 (line 1) has no poses"},
                  {"empty file", "", 0, "no 'seq: N' session in file"},
                  {"duplicate session", "seq: 1\n0 1 2 0 0 0 0 1\nseq: 1\n1 1 2 0 0 0 0 1\n", 3, "duplicate session 'seq: 1'"},
                  {"unknown header key", "scene: a\ncolour: red\n", 2, "unknown header key 'colour'"}});
  SECTION("CRLF line ends give the same trajectory") { REQUIRE(same_trajectory(loris(to_crlf(loris_ok)), loris(loris_ok))); }
  SECTION("timestamps restart in a new session") { REQUIRE(loris(loris_ok).sessions.size() == 2); }
}

TEST_CASE("hostile descriptor and position files", "[hostile][descriptors]") {
  const std::string ok = "img0 0.5 1 2\nimg1 -1 0 3.25\n";
  const TextReader read = [](std::istream& in, const std::string& src) { (void)io::read_descriptors(in, src); };
  run_text_table("read_descriptors", read,
                 {{"truncated line", ok + "img2 1 2", 3, "descriptor has 2 numbers, expected 3"},
                  {"truncated number", ok + "img2 1 2 3.5e+", 3, "value 3 '3.5e+' is not a number"},
                  {"binary garbage", garbage, 1, "a name but no numbers"},
                  {"binary garbage values", "img \x01\x02 \xff\xfe\n", 1, "is not a number"},
                  {"1e400", "img0 1 1e400 2\n", 1, "value 2 '1e400' is out of range"},
                  {"1e300 where a float is expected", "img0 1 1e300 2\n", 1, "value 2 '1e300' overflows float"},
                  {"NaN", ok + "img2 NaN 0 0\n", 3, "value 1 'NaN' is not finite"},
                  {"inf", "img0 1 2 +inf\n", 1, "value 3 '+inf' is not finite"},
                  {"no values", "img0\n", 1, "a name but no numbers"},
                  {"blank line", ok + "\n" + ok, 3, "blank line"},
                  {"empty file", "", 1, "no descriptors"}});
  SECTION("a descriptor of the wrong dimension") {
    std::istringstream in(ok);
    REQUIRE_THROWS_AS(io::read_descriptors(in, "t.txt", 4), parse_error);
    std::istringstream again(ok);
    REQUIRE_THROWS_WITH(io::read_descriptors(again, "t.txt", 4), Catch::Contains("t.txt:1:") && Catch::Contains("expected 4"));
  }
  SECTION("CRLF line ends give the same descriptors") {
    std::istringstream a(ok), b(to_crlf(ok));
    const auto x = io::read_descriptors(a, "a"), y = io::read_descriptors(b, "b");
    REQUIRE(x.names == y.names);
    REQUIRE(x.descriptors == y.descriptors);
  }
  const std::string pos_ok = "1.5,2\n-3, 4\n";
  const TextReader read_pos = [](std::istream& in, const std::string& src) { (void)io::read_positions(in, src); };
  run_text_table("read_positions", read_pos,
                 {{"truncated line", pos_ok + "5,", 3, "y '' is not a number"},
                  {"binary garbage", garbage, 1, "expected 'x,y'"},
                  {"1e400", "1e400,2\n", 1, "x '1e400' is out of range"},
                  {"1e300 coordinate", "1,1e300\n", 1, "y '1e300' is out of range"},
                  {"NaN", "nan,2\n", 1, "x 'nan' is not finite"},
                  {"3 fields", "1,2,3\n", 1, "expected 'x,y', got 3 fields"},
                  {"1 field", "1\n", 1, "got 1 fields"},
                  {"empty file", "", 1, "no positions"}});
  SECTION("CRLF position files give the same positions") {
    std::istringstream a(pos_ok), b(to_crlf(pos_ok));
    REQUIRE(io::read_positions(a, "a") == io::read_positions(b, "b"));
  }
}

// =================================== JSON ===================================

TEST_CASE("hostile JSON text: parse_json and read_json_file", "[hostile][json]") {
  struct Row {
    const char* hostile;
    std::string text;
    const char* says;
  };
  const std::vector<Row> rows{
      {"truncated", "{\"a\": [1, 2,\n 3", "doc.json:2: malformed JSON"},
      {"binary garbage", garbage, "doc.json:1: malformed JSON"},
      {"1e400", "{\"a\": 1,\n\"b\": 1e400}", "doc.json:2: malformed JSON"},
      {"-1e400 in an array", "[0,\n1,\n-1e400]", "doc.json:3:"},
      {"integer beyond 64 bits overflowing double", "[1" + std::string(400, '0') + "]", "doc.json:1:"},
      {"NaN", "{\"a\": NaN}", "malformed JSON"},
      {"Infinity", "{\"a\": Infinity}", "malformed JSON"},
      {"empty", "", "doc.json:1: malformed JSON"},
      {"whitespace only", " \r\n \r\n", "malformed JSON"},
      {"two documents", "{} {}", "malformed JSON"}};
  for (const auto& r : rows) {
    INFO(r.hostile);
    REQUIRE_THROWS_AS(io::parse_json(r.text, "doc.json"), parse_error);
    REQUIRE_THROWS_WITH(io::parse_json(r.text, "doc.json"), Catch::Contains(r.says));
  }
  SECTION("CRLF documents parse to the same value") {
    const std::string doc = "{\n \"a\": [1, 2.5],\n \"b\": \"x\"\n}\n";
    REQUIRE(io::parse_json(to_crlf(doc)) == io::parse_json(doc));
  }
  SECTION("files: missing, truncated") {
    REQUIRE_THROWS_AS(io::read_json_file("/nonexistent/doc.json"), io_error);
    REQUIRE_THROWS_WITH(io::read_json_file("/nonexistent/doc.json"), Catch::Contains("/nonexistent/doc.json"));
    const std::string path = temp_file("truncated.json", "{\"schema\": \"regionmem.graph/1\",\n \"nodes\": [");
    REQUIRE_THROWS_AS(io::read_json_file(path), parse_error);
    REQUIRE_THROWS_WITH(io::read_json_file(path), Catch::StartsWith(path + ":2:"));
    fs::remove(path);
  }
}

TEST_CASE("hostile graph documents", "[hostile][json][graph]") {
  // "regionmem.graph/1" (node objects, still read); the compact /2 has its own table below.
  const nlohmann::json g = io::graph_to_json(regionmem_fuzz::context().graph, io::GraphEncoding::objects);
  const JsonLoader load = [](const nlohmann::json& j) { (void)io::graph_from_json<PoseNode2d>(j); };
  REQUIRE_NOTHROW(load(g));
  run_json_table(
      "graph_from_json", load,
      {row<parse_error>("truncated", truncated(g), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400 position", with_raw(g, "/nodes/3/position/0", "1e400"), "malformed JSON"),
       row<format_error>("1e300 id", with_raw(g, "/nodes/3/id", "1e300"), "nodes[3].id: expected an integer id"),
       row<format_error>("id beyond 64 bits", with_raw(g, "/nodes/3/id", "18446744073709551616"), "nodes[3].id"),
       row<format_error>("id overflows int64", with_raw(g, "/nodes/3/id", "9223372036854775808"),
                         "nodes[3].id: id 9223372036854775808 overflows the id type"),
       row<format_error>("link id overflows", with_raw(g, "/links/0/1", "18446744073709551615"), "links[0][1]: id"),
       row<parse_error>("NaN heading", with_raw(g, "/nodes/0/heading", "NaN"), "malformed JSON"),
       row<format_error>("position of 3", with(g, "/nodes/1/position", {1, 2, 3}), "nodes[1].position: expected an array of 2"),
       row<format_error>("link of 2", with(g, "/links/0", {1000, 1001}), "links[0]: expected [id, id, kind]"),
       row<format_error>("string for a number", with(g, "/nodes/2/stamp", "12"), "nodes[2].stamp: expected a number"),
       row<format_error>("duplicate id", with(g, "/nodes/2/id", 1000), "nodes[2]"),
       row<format_error>("link to an unknown id", with(g, "/links/0/1", 5), "links[0]"),
       row<format_error>("self-link", with(g, "/links/0/1", 1000), "links[0]"),
       row<format_error>("duplicate link", with(g, "/links/1", g["links"][0]), "links[1]: duplicate link"),
       row<format_error>("unknown link kind", with(g, "/links/0/2", "wormhole"), "links[0]"),
       row<format_error>("wrong dimension", with(g, "/dimension", 3), "dimension: expected 2"),
       row<format_error>("future schema", with(g, "/schema", "regionmem.graph/3"), "regionmem.graph/3"),
       row<format_error>("missing nodes", without(g, "/nodes"), "nodes: expected an array"),
       row<format_error>("empty document", "{}", "no \"schema\""),
       row<format_error>("not an object", "[1, 2]", "expected a JSON object")});
  SECTION("regionmem.graph/2: node arrays") {
    const nlohmann::json c = io::graph_to_json(regionmem_fuzz::context().graph);
    REQUIRE(c["schema"] == "regionmem.graph/2");
    REQUIRE_NOTHROW(load(c));
    run_json_table(
        "graph_from_json (/2)", load,
        {row<parse_error>("truncated", truncated(c), "doc.json:"),
         row<parse_error>("1e400 position", with_raw(c, "/nodes/3/1", "1e400"), "malformed JSON"),
         row<format_error>("1e300 id", with_raw(c, "/nodes/3/0", "1e300"), "nodes[3][0] (id): expected an integer id"),
         row<format_error>("id overflows int64", with_raw(c, "/nodes/3/0", "9223372036854775808"),
                           "nodes[3][0] (id): id 9223372036854775808 overflows the id type"),
         row<format_error>("link id overflows", with_raw(c, "/links/0/1", "18446744073709551615"), "links[0][1]: id"),
         row<parse_error>("NaN heading", with_raw(c, "/nodes/0/3", "NaN"), "malformed JSON"),
         row<format_error>("node of 4 columns", with(c, "/nodes/1", {1000, 1.0, 2.0, 3.0}), "nodes[1]: expected [\"id\",\"x\",\"y\",\"heading\",\"stamp\"]"),
         row<format_error>("node object in /2", with(c, "/nodes/1", {{"id", 1}}), "nodes[1]: expected"),
         row<format_error>("link of 2", with(c, "/links/0", {1000, 1001}), "links[0]: expected [id, id, kind]"),
         row<format_error>("string for a number", with(c, "/nodes/2/4", "12"), "nodes[2][4] (stamp): expected a number"),
         row<format_error>("duplicate id", with(c, "/nodes/2/0", 1000), "nodes[2]"),
         row<format_error>("link to an unknown id", with(c, "/links/0/1", 5), "links[0]"),
         row<format_error>("self-link", with(c, "/links/0/1", 1000), "links[0]"),
         row<format_error>("duplicate link", with(c, "/links/1", c["links"][0]), "links[1]: duplicate link"),
         row<format_error>("link kind code beyond the table", with(c, "/links/0/2", 7), "links[0][2]: expected a link kind"),
         row<format_error>("negative link kind code", with(c, "/links/0/2", -1), "links[0][2]"),
         row<format_error>("unknown link kind name", with(c, "/link_kinds/2", "wormhole"), "link_kinds[2]: unknown link kind"),
         row<format_error>("no link kind table", without(c, "/link_kinds"), "link_kinds: expected an array"),
         row<format_error>("other fields", with(c, "/fields/3", "theta"), "fields: expected"),
         row<format_error>("missing fields", without(c, "/fields"), "fields: expected"),
         row<format_error>("wrong dimension", with(c, "/dimension", 3), "dimension: expected 2"),
         row<format_error>("missing links", without(c, "/links"), "links: expected an array")});
  }
  SECTION("descriptors: beyond float, wrong type") {
    MapGraph<DNode> dg;
    DNode n;
    n.id = 1;
    n.descriptor = Eigen::VectorXf::Ones(3);
    dg.add_node(n);
    const nlohmann::json d = io::graph_to_json(dg, io::GraphEncoding::objects);
    const JsonLoader dload = [](const nlohmann::json& j) { (void)io::graph_from_json<DNode>(j); };
    REQUIRE_NOTHROW(dload(d));
    run_json_table("graph_from_json (descriptors)", dload,
                   {row<format_error>("1e300 in a float descriptor", with_raw(d, "/nodes/0/descriptor/1", "1e300"),
                                      "nodes[0].descriptor[1]: 1e+300 is out of range"),
                    row<format_error>("descriptor not an array", with(d, "/nodes/0/descriptor", 3), "nodes[0].descriptor"),
                    row<format_error>("missing descriptor", without(d, "/nodes/0/descriptor"), "nodes[0].descriptor: missing")});
    const nlohmann::json d2 = io::graph_to_json(dg);
    REQUIRE_NOTHROW(dload(d2));
    run_json_table("graph_from_json (/2 descriptors)", dload,
                   {row<format_error>("1e300 in a float descriptor", with_raw(d2, "/nodes/0/5/1", "1e300"),
                                      "nodes[0][5] (descriptor)[1]: 1e+300 is out of range"),
                    row<format_error>("descriptor not an array", with(d2, "/nodes/0/5", 3), "nodes[0][5] (descriptor)"),
                    row<format_error>("missing descriptor", with(d2, "/nodes/0", {1, 0.0, 0.0, 0.0, 0.0}), "nodes[0]: expected")});
  }
  SECTION("empty graphs are valid") { REQUIRE(io::graph_from_json<PoseNode2d>(io::graph_to_json(MapGraph<PoseNode2d>())).size() == 0); }
}

TEST_CASE("hostile clustering documents", "[hostile][json][clustering]") {
  auto& ctx = regionmem_fuzz::context();
  const nlohmann::json c = io::clustering_to_json(*ctx.clusterer);
  const JsonLoader load = [&](const nlohmann::json& j) { (void)io::clustering_from_json(j, ctx.graph); };
  REQUIRE_NOTHROW(load(c));
  run_json_table(
      "clustering_from_json", load,
      {row<parse_error>("truncated", truncated(c), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400", with_raw(c, "/link_length_sum", "1e400"), "malformed JSON"),
       row<format_error>("1e300 where an integer is expected", with_raw(c, "/next_region", "1e300"),
                         "next_region: expected a non-negative integer"),
       row<format_error>("1e300 link count", with_raw(c, "/nodes/0/2", "1e300"), "nodes[0][2]: expected a link count"),
       row<format_error>("region id overflows", with_raw(c, "/nodes/0/1", "4294967296"), "nodes[0][1]: expected a region id"),
       row<format_error>("region no_region", with(c, "/nodes/0/1", no_region), "nodes[0][1]"),
       row<format_error>("node id overflows", with_raw(c, "/nodes/0/0", "9223372036854775808"), "nodes[0][0]"),
       row<format_error>("next_region overflows", with(c, "/next_region", 4294967295u), "next_region: 4294967295 is out of range"),
       row<parse_error>("NaN parameter", with_raw(c, "/parameters/epsilon", "NaN"), "malformed JSON"),
       row<format_error>("negative length sum", with(c, "/link_length_sum", -1.0), "link_length_sum"),
       row<format_error>("wrong column count", with(c, "/nodes/0", {1000, 0}), "nodes[0]: expected [id, region, known_links]"),
       row<format_error>("unknown node", with(c, "/nodes/0/0", 5), "clustering state: node 5 is not in the graph"),
       row<format_error>("duplicate node", with(c, "/nodes/1/0", c["nodes"][0][0]), "node 1000 is listed twice"),
       row<format_error>("bad mode", with(c, "/parameters/mode", "chaotic"), "parameters"),
       row<format_error>("missing parameters", without(c, "/parameters"), "parameters: missing"),
       row<format_error>("future schema", with(c, "/schema", "regionmem.clustering/2"), "regionmem.clustering/2")});
  SECTION("a file with a bad document names the path") {
    const std::string path = temp_file("clustering.json", with(c, "/next_region", -1));
    REQUIRE_THROWS_WITH(io::load_clustering(path, ctx.graph), Catch::StartsWith(path + ": next_region"));
    fs::remove(path);
  }
}

TEST_CASE("hostile memory documents", "[hostile][json][memory]") {
  auto& ctx = regionmem_fuzz::context();
  const nlohmann::json m = io::memory_to_json(*ctx.memory);
  regionmem_fuzz::Memory target(ctx.graph, ctx.memory->params());
  const auto before = target.snapshot();
  const JsonLoader load = [&](const nlohmann::json& j) { io::load_memory(j, target); };
  run_json_table(
      "load_memory", load,
      {row<parse_error>("truncated", truncated(m), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400 grid cell", with_raw(m, "/grid_cell", "1e400"), "malformed JSON"),
       row<format_error>("1e300 capacity", with_raw(m, "/capacity", "1e300"), "capacity: expected an unsigned integer"),
       row<format_error>("1e300 weight", with_raw(m, "/nodes/0/3", "1e300"), "nodes[0][3]: expected a weight >= 0"),
       row<format_error>("weight overflows int", with(m, "/nodes/0/3", 4294967296ll), "nodes[0][3]"),
       row<format_error>("node id overflows", with_raw(m, "/nodes/0/0", "18446744073709551615"), "nodes[0][0]: id"),
       row<format_error>("region overflows", with_raw(m, "/nodes/0/2", "4294967296"), "nodes[0][2]: expected a region id or null"),
       row<format_error>("stm id overflows", with_raw(m, "/stm/0", "9223372036854775808"), "stm[0]"),
       row<parse_error>("NaN", with_raw(m, "/nodes/0/3", "NaN"), "malformed JSON"),
       row<format_error>("wrong column count", with(m, "/nodes/0", {1000, "wm", nullptr}), "nodes[0]: expected [id, place"),
       row<format_error>("unknown place", with(m, "/nodes/0/1", "attic"), "nodes[0][1]"),
       row<format_error>("node not in the graph", with(m, "/nodes/0/0", 7), "nodes[0]: node 7 is not in the graph"),
       row<format_error>("node listed twice", with(m, "/nodes/1/0", m["nodes"][0][0]), "listed twice"),
       row<format_error>("capacity 0", with(m, "/capacity", 0), "document: "),
       row<format_error>("missing last_loop_closure", without(m, "/last_loop_closure"), "last_loop_closure: missing"),
       row<format_error>("future schema", with(m, "/schema", "regionmem.memory/2"), "regionmem.memory/2")});
  REQUIRE(target.snapshot() == before);  // every refused load left the memory unchanged
  SECTION("an empty memory (no nodes) is valid") {
    auto e = m;
    e["nodes"] = nlohmann::json::array();
    e["stm"] = nlohmann::json::array();
    e["last_loop_closure"] = nullptr;
    REQUIRE_NOTHROW(io::load_memory(e, target));
  }
}

TEST_CASE("hostile predictor documents (MLP, centroid, kNN)", "[hostile][json][predict]") {
  const auto t = blobs();
  predict::MlpConfig cfg;
  cfg.hidden = {4};
  cfg.max_epochs = 2;
  predict::MlpRegionPredictor mlp(cfg);
  mlp.fit(t);
  predict::CentroidRegionPredictor centroid;
  centroid.fit(t);
  predict::KnnRegionPredictor knn(3);
  knn.fit(t);
  const nlohmann::json jm = mlp, jc = centroid, jk = knn;
  const JsonLoader load_mlp = [](const nlohmann::json& j) { (void)j.get<predict::MlpRegionPredictor>(); };
  const JsonLoader load_centroid = [](const nlohmann::json& j) { (void)j.get<predict::CentroidRegionPredictor>(); };
  const JsonLoader load_knn = [](const nlohmann::json& j) { (void)j.get<predict::KnnRegionPredictor>(); };
  run_json_table(
      "MLP from_json", load_mlp,
      {row<parse_error>("truncated", truncated(jm), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400 weight", with_raw(jm, "/layers/0/weight/0/0", "1e400"), "malformed JSON"),
       row<format_error>("1e300 weight (float)", with_raw(jm, "/layers/0/weight/0/1", "1e300"), "layers[0].weight row 0[1]"),
       row<format_error>("1e300 input dimension", with_raw(jm, "/input_dimension", "1e300"), "input_dimension: expected an integer"),
       row<format_error>("1e300 epochs in the config", with_raw(jm, "/config/max_epochs", "1e300"), "MlpConfig.max_epochs"),
       row<parse_error>("NaN bias", with_raw(jm, "/layers/1/bias/0", "NaN"), "malformed JSON"),
       row<format_error>("wrong input dimension", with(jm, "/input_dimension", 5), "input_dimension 5 but layers[0].weight has 4"),
       row<format_error>("ragged weight rows", with(jm, "/layers/0/weight/1", {1.0, 2.0}), "layers[0].weight row 1 has 2 values, expected 4"),
       row<format_error>("bias of the wrong size", with(jm, "/layers/0/bias", {1.0}), "bias"),
       row<format_error>("region id overflows", with_raw(jm, "/regions/0", "4294967296"), "regions"),
       row<format_error>("regions not ascending", with(jm, "/regions", {2, 1, 0}), "not strictly ascending"),
       row<format_error>("fewer regions than outputs", with(jm, "/regions", {0, 1}), "outputs vs regions"),
       row<format_error>("standardize of the wrong size", with(jm, "/standardize/mean", {0.0}), "mean and scale differ in size"),
       row<format_error>("unknown activation", with(jm, "/activation", "tanh"), "activation"),
       row<format_error>("no layers", with(jm, "/layers", nlohmann::json::array()), "\"layers\" is not a non-empty array"),
       row<format_error>("future schema", with(jm, "/schema", "regionmem.mlp/2"), "regionmem.mlp/1")});
  run_json_table(
      "centroid from_json", load_centroid,
      {row<parse_error>("truncated", truncated(jc), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400", with_raw(jc, "/centroids/0/0", "1e400"), "malformed JSON"),
       row<format_error>("1e300 (float)", with_raw(jc, "/centroids/1/2", "1e300"), "centroids row 1[2]"),
       row<format_error>("1e300 region", with_raw(jc, "/regions/0", "1e300"), "regions holds an invalid region id"),
       row<format_error>("region id overflows", with_raw(jc, "/regions/0", "18446744073709551616"), "regions"),
       row<format_error>("centroid of the wrong dimension", with(jc, "/centroids/1", {1.0, 2.0}), "centroids row 1 has 2 values, expected 4"),
       row<format_error>("more regions than centroids", with(jc, "/regions", {0, 1, 2, 3}), "4 regions"),
       row<format_error>("duplicate region", with(jc, "/regions", {0, 0, 1}), "not strictly ascending"),
       row<format_error>("future schema", with(jc, "/schema", "regionmem.centroid/2"), "regionmem.centroid/1")});
  run_json_table(
      "kNN from_json", load_knn,
      {row<parse_error>("truncated", truncated(jk), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400", with_raw(jk, "/samples/0/0", "1e400"), "malformed JSON"),
       row<format_error>("1e300 k", with_raw(jk, "/k", "1e300"), "k: expected an integer"),
       row<format_error>("k beyond 64 bits", with_raw(jk, "/k", "18446744073709551616"), "k: expected an integer"),
       row<format_error>("k 0", with(jk, "/k", 0), "k is 0"),
       row<format_error>("1e300 sample (float)", with_raw(jk, "/samples/3/0", "1e300"), "samples row 3[0]"),
       row<format_error>("label overflows", with_raw(jk, "/labels/2", "4294967296"), "labels"),
       row<format_error>("sample of the wrong dimension", with(jk, "/samples/5", {1.0}), "samples row 5 has 1 values, expected 4"),
       row<format_error>("fewer labels than samples", with(jk, "/labels", {0, 1}), "samples for 2 labels"),
       row<format_error>("future schema", with(jk, "/schema", "regionmem.knn/2"), "regionmem.knn/1")});
  SECTION("files: the path is named, a missing file is an io_error") {
    REQUIRE_THROWS_AS(io::load_predictor<predict::KnnRegionPredictor>("/nonexistent/knn.json"), io_error);
    const std::string path = temp_file("mlp.json", truncated(jm));
    REQUIRE_THROWS_WITH(io::load_predictor<predict::MlpRegionPredictor>(path), Catch::StartsWith(path + ":"));
    fs::remove(path);
  }
}

TEST_CASE("hostile session documents", "[hostile][json][session]") {
  const DSession s = small_session();
  const nlohmann::json j = io::session_to_json(s);
  const JsonLoader load = [](const nlohmann::json& x) {
    (void)io::session_from_json<DNode, predict::CentroidRegionPredictor, memory::RegionPolicy>(x);
  };
  REQUIRE_NOTHROW(load(j));
  REQUIRE_FALSE(s.ema.scores().empty());
  run_json_table(
      "session_from_json", load,
      {row<parse_error>("truncated", truncated(j), "doc.json:"),
       row<parse_error>("binary garbage", garbage, "malformed JSON"),
       row<parse_error>("1e400 EMA score", with_raw(j, "/ema/scores/0/1", "1e400"), "malformed JSON"),
       row<format_error>("1e300 EMA score (float)", with_raw(j, "/ema/scores/0/1", "1e300"), "ema: scores[0][1]"),
       row<format_error>("EMA score above 1", with(j, "/ema/scores/0/1", 1.5), "ema: "),
       row<format_error>("1e300 EMA region", with_raw(j, "/ema/scores/0/0", "1e300"), "ema: scores[0][0]: expected a region id"),
       row<format_error>("EMA region overflows", with_raw(j, "/ema/scores/0/0", "4294967296"), "ema: scores[0][0]"),
       row<format_error>("EMA region unknown to the predictor", with(j, "/ema/scores/-", {4000, 0.5}), "ema: region 4000"),
       row<format_error>("EMA regions not ascending", with(j, "/ema/scores/1/0", 0), "ema: scores[1]: regions must ascend"),
       row<parse_error>("NaN alpha", with_raw(j, "/ema/alpha", "NaN"), "malformed JSON"),
       row<format_error>("alpha 0", with(j, "/ema/alpha", 0), "ema: alpha"),
       row<format_error>("node id overflows in the graph", with_raw(j, "/graph/nodes/0/0", "9223372036854775808"),
                         "graph: nodes[0][0] (id)"),
       row<format_error>("descriptor of the wrong dimension", with(j, "/graph/nodes/4/5", {1.0, 2.0}),
                         "graph: node 104 has a descriptor of dimension 2, the predictor takes 3"),
       row<format_error>("1e300 descriptor value (float)", with_raw(j, "/graph/nodes/4/5/0", "1e300"),
                         "graph: nodes[4][5] (descriptor)[0]"),
       row<format_error>("graph part of another schema", with(j, "/graph/schema", "regionmem.graph/9"), "graph: document schema"),
       row<format_error>("clustered node unknown", with(j, "/clustering/nodes/0/0", 999999), "clustering: "),
       row<format_error>("memory node unknown", with(j, "/memory/nodes/0/0", 999999), "memory: nodes[0]: node 999999 is not in the graph"),
       row<format_error>("memory region differs from the clustering", with(j, "/memory/nodes/0/2", 77),
                         "but the clustering has it"),
       row<format_error>("predictor of the wrong dimension", with(j, "/predictor/centroids/0", {1.0}), "predictor: "),
       row<format_error>("missing part", without(j, "/clustering"), "clustering: missing"),
       row<format_error>("empty document", "{}", "no \"schema\""),
       row<format_error>("future schema", with(j, "/schema", "regionmem.session/3"), "regionmem.session/3")});
  SECTION("a regionmem.session/1 document (graph part /1) still loads, to the same state") {
    nlohmann::json v1 = j;
    v1["schema"] = "regionmem.session/1";
    v1["graph"] = io::graph_to_json(*s.graph, io::GraphEncoding::objects);
    const auto back = io::session_from_json<DNode, predict::CentroidRegionPredictor, memory::RegionPolicy>(v1);
    REQUIRE(io::session_to_json(back) == j);
  }
  SECTION("files: the path is named") {
    const std::string path = temp_file("session.json", with(j, "/ema/alpha", 2));
    REQUIRE_THROWS_WITH((io::load_session<DNode, predict::CentroidRegionPredictor, memory::RegionPolicy>(path)),
                        Catch::StartsWith(path + ": ema: alpha"));
    fs::remove(path);
    const std::string cut = temp_file("session-cut.json", "{\"clustering\":\n" + truncated(j));
    REQUIRE_THROWS_AS((io::load_session<DNode, predict::CentroidRegionPredictor, memory::RegionPolicy>(cut)), parse_error);
    REQUIRE_THROWS_WITH((io::load_session<DNode, predict::CentroidRegionPredictor, memory::RegionPolicy>(cut)),
                        Catch::StartsWith(cut + ":") && Catch::Contains("malformed JSON"));
    fs::remove(cut);
  }
}

// A graph document may hold positions far beyond any map (1e300 m is finite): the spatial hashes of
// the memory manager (ProximityPolicy's grid) and of the ground-truth index must not turn them
// into an out-of-range float -> integer conversion (undefined behaviour; the sanitizer build checks
// float-cast-overflow), and the far node must still be found next to itself.
TEST_CASE("hostile positions: 1e300 m reaches the spatial hashes without undefined behaviour", "[hostile][memory]") {
  using Graph = regionmem::MapGraph<regionmem::PoseNode2d>;
  Graph g;
  const std::vector<Eigen::Vector2d> at{{0, 0}, {1e300, -1e300}, {1e300 + 1, -1e300}, {-1e300, 5}, {3, 0}};
  for (std::size_t i = 0; i < at.size(); ++i) {
    regionmem::PoseNode2d n;
    n.id = static_cast<std::int64_t>(i);
    n.position = at[i];
    n.stamp = static_cast<double>(i);
    g.add_node(n);
    if (i > 0) g.add_link(n.id - 1, n.id, regionmem::LinkKind::odometry);
  }
  const Graph loaded = regionmem::io::graph_from_json<regionmem::PoseNode2d>(regionmem::io::graph_to_json(g));
  regionmem::memory::MemoryParams p;
  p.capacity = 2;
  p.stm_size = 1;
  regionmem::memory::WorkingMemory<Graph, regionmem::memory::ProximityPolicy> wm(loaded, p);
  for (std::int64_t id = 0; id < static_cast<std::int64_t>(at.size()); ++id) {
    regionmem::memory::StepInput<std::int64_t> in(id);
    if (id >= 2) in.with_hypothesis(id - 2);
    REQUIRE_NOTHROW(wm.step(in));
  }
  std::vector<std::int64_t> near;
  wm.for_each_near(at[1], 10.0, [&](std::int64_t id) { near.push_back(id); });
  CHECK(std::find(near.begin(), near.end(), 1) != near.end());  // a superset of the 10 m disc

  regionmem::eval::PoseIndex<> index(5.0);
  for (std::size_t i = 0; i < at.size(); ++i) index.insert(static_cast<std::int64_t>(i), at[i], 0.0, static_cast<double>(i) * 100);
  const auto m = index.matches(at[1], 0.0, 1000.0, regionmem::eval::PoseMatchRule{});
  CHECK(std::any_of(m.begin(), m.end(), [](const auto& e) { return e.id == 1; }));
}

// The evaluation's grids take their cells from core/grid.hpp (grid_cell saturates): the streamed
// ground truth (eval/large_world.hpp) and the appearance model's landmark cells
// (eval/appearance.hpp) must take a 1e300 / -1e300 coordinate without undefined behaviour
// (float-cast-overflow under the sanitizer build) and still answer.
TEST_CASE("hostile positions: 1e300 m reaches the evaluation's grids without undefined behaviour", "[hostile][eval]") {
  const std::vector<Eigen::Vector2d> at{{0, 0}, {1e300, -1e300}, {1e300, -1e300}, {-1e300, 5}, {5, 1e300}, {3, 0}};
  regionmem::eval::GroundTruthParams gp;
  gp.match.min_age_s = 0.5;
  regionmem::eval::StreamedLoopTruth truth(gp);
  std::vector<bool> matched;
  for (std::size_t i = 0; i < at.size(); ++i) {
    regionmem::eval::GroundTruthNode n;
    n.position = at[i];
    n.heading = 0;
    n.stamp = static_cast<double>(i);
    matched.push_back(truth.add(n));
  }
  CHECK(matched == std::vector<bool>{false, false, true, false, false, true});  // the far node finds its twin

  const regionmem::eval::AppearanceModel model(1);
  for (const Eigen::Vector2d& p : at) {
    std::vector<float> d;
    REQUIRE_NOTHROW(d = model.descriptor(p, 0.5, 0, 7));
    double n2 = 0;
    for (float x : d) n2 += static_cast<double>(x) * x;
    CHECK(std::abs(n2 - 1.0) < 1e-4);  // a unit descriptor (no landmark in view far away)
    if (std::abs(p.x()) > 1e6 || std::abs(p.y()) > 1e6) CHECK(model.landmarks_in_view(p, 0.5) == 0);
  }
}
