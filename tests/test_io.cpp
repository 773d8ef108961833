// SPDX-License-Identifier: BSD-3-Clause
// Trajectory readers, graph JSON I/O, the synthetic town and the pose index.
#include <catch2/catch.hpp>
#include <rapidcheck/catch.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>

#include "regionmem/eval/pose_index.hpp"
#include "regionmem/eval/synthetic_town.hpp"
#include "regionmem/eval/trajectory_graph.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/io/trajectory.hpp"

using namespace regionmem;
namespace fs = std::filesystem;

namespace {
std::string data_dir() {
  const char* d = std::getenv("REGIONMEM_DATA_DIR");
  return d ? d : "";
}
bool have_data() { return !data_dir().empty() && fs::is_directory(data_dir()); }

io::Trajectory kitti(const std::string& text, io::TrajectoryReadOptions o = {}) {
  std::istringstream in(text);
  return io::read_kitti(in, "k.txt", o);
}
io::Trajectory tum(const std::string& text) {
  std::istringstream in(text);
  return io::read_tum(in, "t.txt");
}
io::Trajectory lor(const std::string& text, io::TrajectoryReadOptions o = {}) {
  std::istringstream in(text);
  return io::read_openloris(in, "o.txt", o);
}
const std::string kitti_line = "1 0 0 2 0 1 0 0 0 0 1 3\n";
}  // namespace

TEST_CASE("readers: KITTI ground plane, heading and stamps", "[io]") {
  // Row-major [R|t]; yaw 90 degrees about the camera's y axis: R02 = 1, R22 = 0.
  const auto t = kitti("1 0 0 2 0 1 0 0 0 0 1 3\n0 0 1 4 0 1 0 0 -1 0 0 5\r\n");
  REQUIRE(t.sessions.size() == 1);
  const auto& p = t.sessions[0].poses;
  REQUIRE(p.size() == 2);
  CHECK(p[0].position == Eigen::Vector2d(2, 3));
  CHECK(p[0].heading == Approx(0.0));
  CHECK(p[1].position == Eigen::Vector2d(4, 5));
  CHECK(p[1].heading == Approx(std::acos(-1.0) / 2));
  CHECK(p[1].stamp == Approx(0.1));
}

TEST_CASE("readers: one node per second keeps every 10th KITTI pose", "[io]") {
  std::string text;
  for (int i = 0; i < 35; ++i) text += kitti_line;
  const auto t = kitti(text, io::one_node_per_second());
  REQUIRE(t.sessions[0].poses.size() == 4);
  CHECK(t.sessions[0].poses[3].stamp == Approx(3.0));
}

TEST_CASE("readers: TUM yaw and comments", "[io]") {
  const double s = std::sqrt(0.5);
  std::ostringstream o;
  o << "# timestamp tx ty tz qx qy qz qw\n1.0 1 2 0 0 0 0 1\n2.0 3 4 9 0 0 " << s << ' ' << s << "\n";
  const auto t = tum(o.str());
  REQUIRE(t.sessions[0].poses.size() == 2);
  CHECK(t.sessions[0].poses[1].position == Eigen::Vector2d(3, 4));
  CHECK(t.sessions[0].poses[1].heading == Approx(std::acos(-1.0) / 2));
}

TEST_CASE("readers: OpenLORIS sessions", "[io]") {
  const auto t = lor("scene: market\nframe: base_link\n\nseq: 1\n1.0 0 0 0 0 0 0 1\n1.5 1 0 0 0 0 0 1\n\nseq: 2\n9.0 5 5 0 0 0 0 1\n");
  CHECK(t.name == "market");
  REQUIRE(t.sessions.size() == 2);
  CHECK(t.sessions[0].id == 1);
  CHECK(t.sessions[0].poses.size() == 2);
  CHECK(t.session(2).poses.size() == 1);
  CHECK_THROWS_WITH(t.session(3), Catch::Contains("no session 3"));
}

TEST_CASE("readers: bad input names the file and line", "[io][hostile]") {
  CHECK_THROWS_WITH(kitti(""), Catch::Contains("k.txt") && Catch::Contains("empty"));
  CHECK_THROWS_WITH(kitti(kitti_line + "1 0 0 2 0 1 0 0 0 0 1\n"), Catch::Contains("k.txt:2") && Catch::Contains("12 columns"));
  CHECK_THROWS_WITH(kitti("1 0 0 nan 0 1 0 0 0 0 1 3\n"), Catch::Contains("k.txt:1") && Catch::Contains("not finite"));
  CHECK_THROWS_WITH(kitti("1 0 0 inf 0 1 0 0 0 0 1 3\n"), Catch::Contains("not finite"));
  CHECK_THROWS_WITH(kitti("1 0 0 1e999 0 1 0 0 0 0 1 3\n"), Catch::Contains("out of range"));
  CHECK_THROWS_WITH(kitti("1 0 0 2x 0 1 0 0 0 0 1 3\n"), Catch::Contains("not a number"));
  CHECK_THROWS_WITH(kitti(std::string("\x01\xff\xfe garbage\n")), Catch::Contains("k.txt:1"));
  CHECK_THROWS_WITH(tum("1.0 1 2 0 0 0 0 1\n1.0 1 2 0 0 0 0 1\n"), Catch::Contains("t.txt:2") && Catch::Contains("does not increase"));
  CHECK_THROWS_WITH(tum("2.0 1 2 0 0 0 0 1\n1.0 1 2 0 0 0 0 1\n"), Catch::Contains("does not increase"));
  CHECK_THROWS_WITH(tum("1.0 1 2 0 0 0 0 3\n"), Catch::Contains("unit norm"));
  CHECK_THROWS_WITH(tum("1.0 1 2 0 0 0 0\n"), Catch::Contains("8 columns"));
  CHECK_THROWS_WITH(tum("# only a comment\n"), Catch::Contains("empty"));
  CHECK_THROWS_WITH(lor("scene: x\nseq: 1\nseq: 2\n1.0 0 0 0 0 0 0 1\n"), Catch::Contains("o.txt:3") && Catch::Contains("session 1"));
  CHECK_THROWS_WITH(lor("seq: 1\n1.0 0 0 0 0 0 0 1\nseq: 1\n"), Catch::Contains("duplicate session"));
  CHECK_THROWS_WITH(lor("seq: 99999999999\n"), Catch::Contains("overflows"));
  CHECK_THROWS_WITH(lor("1.0 0 0 0 0 0 0 1\n"), Catch::Contains("before the first"));
  CHECK_THROWS_WITH(lor("scene: x\n"), Catch::Contains("no 'seq"));
  CHECK_THROWS_WITH(lor("seq: 1\n"), Catch::Contains("no poses"));
  CHECK_THROWS_AS(io::read_trajectory_file("/nonexistent/file.txt", io::TrajectoryFormat::kitti), io_error);
  CHECK_THROWS_AS(io::trajectory_format_from_string("csv"), invalid_argument);
  io::TrajectoryReadOptions bad;
  bad.node_rate_hz = -1;
  CHECK_THROWS_AS(kitti(kitti_line, bad), invalid_argument);
}

TEST_CASE("readers: the shared data has the documented frame and session counts", "[io][data]") {
  REQUIRE(have_data());  // [data]: its ctest case is skipped when the folder is absent
  const std::map<std::string, std::size_t> frames{{"00", 4541}, {"01", 1101}, {"02", 4661}, {"03", 801},
                                                  {"04", 271},  {"05", 2761}, {"06", 1101}, {"07", 1101},
                                                  {"08", 4071}, {"09", 1591}, {"10", 1201}};
  for (const auto& [seq, n] : frames) {
    const auto t = io::read_trajectory_file(data_dir() + "/kitti/poses/" + seq + ".txt", io::TrajectoryFormat::kitti);
    CHECK(t.pose_count() == n);
    const auto t1 = io::read_trajectory_file(data_dir() + "/kitti/poses/" + seq + ".txt", io::TrajectoryFormat::kitti,
                                         io::one_node_per_second());
    CHECK(t1.pose_count() == (n + 9) / 10);
  }
  const std::map<std::string, std::vector<double>> sessions{{"market", {205, 255, 294}},
                                                            {"corridor", {272, 116, 70, 63, 146}},
                                                            {"cafe", {}},
                                                            {"home", {}}};
  const std::map<std::string, std::size_t> counts{{"market", 3}, {"corridor", 5}, {"cafe", 2}, {"home", 5}};
  for (const auto& [scene, n] : counts) {
    const auto t = io::read_trajectory_file(data_dir() + "/openloris/gt_" + scene + "_1.txt", io::TrajectoryFormat::openloris);
    CHECK(t.name == scene);
    REQUIRE(t.sessions.size() == n);
    const auto& d = sessions.at(scene);
    for (std::size_t i = 0; i < d.size(); ++i) {
      INFO(scene << " session " << i + 1);
      CHECK(t.sessions[i].duration() == Approx(d[i]).margin(3.0));
    }
  }
}

TEST_CASE("json: graph round trip and refusals", "[io][json]") {
  using G = MapGraph<PoseNode2d>;
  G g;
  for (int i = 0; i < 4; ++i) {
    PoseNode2d n;
    n.id = 10 - 3 * i;
    n.position = {i * 1.5, -i * 0.25};
    n.heading = 0.1 * i;
    n.stamp = i;
    g.add_node(n);
  }
  g.add_link(10, 7, LinkKind::odometry);
  g.add_link(7, 4, LinkKind::odometry);
  g.add_link(1, 10, LinkKind::loop_closure);
  SECTION("regionmem.graph/1 (node objects): still read, same refusals") {
    const auto j = io::graph_to_json(g, io::GraphEncoding::objects);
    REQUIRE(j["schema"] == "regionmem.graph/1");
    REQUIRE(j["nodes"][0].is_object());
    const auto h = io::graph_from_json<PoseNode2d>(io::parse_json(j.dump()));
    REQUIRE(h.size() == 4);
    CHECK(h.links() == g.links());
    CHECK(h.index_of(1) == 3);
    CHECK(h.node(4).position == g.node(4).position);
    CHECK(io::graph_to_json(h, io::GraphEncoding::objects) == j);
    CHECK(io::graph_to_json(h) == io::graph_to_json(g));  // read as /1, written as /2: the same graph

    auto bad = j;
    bad["schema"] = "regionmem.graph/3";
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("regionmem.graph/3"));
    bad = j;
    bad["links"].push_back({10, 99, "odometry"});
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("links[3]") && Catch::Contains("99"));
    bad = j;
    bad["links"].push_back({7, 10, "proximity"});
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("duplicate link"));
    bad = j;
    bad["nodes"][2]["id"] = 10;
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[2]") && Catch::Contains("duplicate"));
    bad = j;
    bad["nodes"][1]["position"] = {1.0};
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[1].position"));
    bad = j;
    bad["nodes"][1]["heading"] = nullptr;  // what nlohmann writes for NaN
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[1].heading"));
    bad = j;
    bad["nodes"][0]["id"] = 1e30;
    CHECK_THROWS_AS(io::graph_from_json<PoseNode2d>(bad), format_error);
    bad = j;
    bad["dimension"] = 3;
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("dimension"));
    bad = j;
    bad["nodes"][0]["id"] = 99999999999LL;
    using IntNode = PoseNode<Eigen::Vector2d, no_descriptor, int>;
    CHECK_THROWS_WITH(io::graph_from_json<IntNode>(bad), Catch::Contains("overflows"));
  }
  SECTION("regionmem.graph/2 (node arrays): round trip and refusals") {
    const auto j = io::graph_to_json(g);
    REQUIRE(j["schema"] == "regionmem.graph/2");
    CHECK(j["fields"] == nlohmann::json({"id", "x", "y", "heading", "stamp"}));
    CHECK(j["nodes"][1] == nlohmann::json({7, 1.5, -0.25, 0.1, 1.0}));
    CHECK(std::count(j["links"].begin(), j["links"].end(), nlohmann::json({1, 10, 1})) +
              std::count(j["links"].begin(), j["links"].end(), nlohmann::json({10, 1, 1})) ==
          1);  // kind 1: link_kinds[1], loop_closure
    const auto h = io::graph_from_json<PoseNode2d>(io::parse_json(j.dump()));
    REQUIRE(h.size() == 4);
    CHECK(h.links() == g.links());
    CHECK(h.index_of(1) == 3);
    CHECK(h.node(4).position == g.node(4).position);
    CHECK(h.node(4).heading == g.node(4).heading);
    CHECK(io::graph_to_json(h) == j);
    CHECK(j.dump().size() < io::graph_to_json(g, io::GraphEncoding::objects).dump().size());

    auto bad = j;
    bad["links"].push_back({10, 99, 0});
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("links[3]") && Catch::Contains("99"));
    bad = j;
    bad["links"].push_back({7, 10, 2});
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("links[3]: duplicate link"));
    bad = j;
    bad["links"][0][2] = 3;
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("links[0][2]: expected a link kind"));
    bad = j;
    bad["links"][0][2] = "odometry";
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("links[0][2]"));
    bad = j;
    bad["link_kinds"][1] = "wormhole";
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("link_kinds[1]: unknown link kind"));
    bad = j;
    bad["link_kinds"] = {"proximity", "odometry", "loop_closure"};  // the table defines the codes
    const auto remapped = io::graph_from_json<PoseNode2d>(bad).links();
    CHECK(std::count_if(remapped.begin(), remapped.end(), [](const auto& l) { return l.kind == LinkKind::proximity; }) == 2);
    CHECK(std::count_if(remapped.begin(), remapped.end(), [](const auto& l) { return l.kind == LinkKind::odometry; }) == 1);
    bad = j;
    bad["nodes"][2][0] = 10;
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[2]") && Catch::Contains("duplicate"));
    bad = j;
    bad["nodes"][1] = {7, 1.5, -0.25, 0.1};
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[1]: expected [\"id\",\"x\",\"y\",\"heading\",\"stamp\"]"));
    bad = j;
    bad["nodes"][1][3] = nullptr;  // what nlohmann writes for NaN
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[1][3] (heading): expected a number"));
    bad = j;
    bad["nodes"][1][2] = "12";
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[1][2] (y): expected a number"));
    bad = j;
    bad["nodes"][0][0] = 1e30;
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("nodes[0][0] (id): expected an integer"));
    bad = j;
    bad["fields"] = {"id", "x", "y"};
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("fields: expected"));
    CHECK_THROWS_WITH(io::graph_from_json<PointNode<Eigen::Vector2d>>(j), Catch::Contains("fields: expected [\"id\",\"x\",\"y\"]"));
    bad = j;
    bad["dimension"] = 3;
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(bad), Catch::Contains("dimension"));
    bad = j;
    bad["nodes"][0][0] = 99999999999LL;
    using IntNode = PoseNode<Eigen::Vector2d, no_descriptor, int>;
    CHECK_THROWS_WITH(io::graph_from_json<IntNode>(bad), Catch::Contains("nodes[0][0] (id): id 99999999999 overflows"));
  }
  SECTION("files: save_graph streams the text of graph_to_json; save -> load -> save is the identity") {
    const auto dir = fs::temp_directory_path() / "regionmem_test_io";
    fs::create_directories(dir);
    const std::string path = (dir / "graph2.json").string(), again = (dir / "graph2b.json").string();
    for (const auto enc : {io::GraphEncoding::compact, io::GraphEncoding::objects}) {
      io::save_graph(path, g, enc);
      std::ifstream in(path);
      const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      CHECK(text == io::graph_to_json(g, enc).dump() + "\n");
      const auto h = io::load_graph<PoseNode2d>(path);
      io::save_graph(again, h, enc);
      std::ifstream in2(again);
      CHECK(std::string((std::istreambuf_iterator<char>(in2)), std::istreambuf_iterator<char>()) == text);
      std::ofstream(path) << text.substr(0, text.size() / 2);  // truncated
      CHECK_THROWS_AS(io::load_graph<PoseNode2d>(path), parse_error);
      CHECK_THROWS_WITH(io::load_graph<PoseNode2d>(path), Catch::StartsWith(path + ":1: malformed JSON"));
    }
    std::ofstream(path) << "{\"dimension\": 2,\n \"nodes\": [], \"links\": [],\n \"schema\": \"regionmem.graph/0\"}";
    CHECK_THROWS_WITH(io::load_graph<PoseNode2d>(path), Catch::StartsWith(path + ": document schema is \"regionmem.graph/0\""));
    CHECK_THROWS_AS(io::load_graph<PoseNode2d>((dir / "none.json").string()), io_error);
    fs::remove(path);
    fs::remove(again);
  }
  CHECK_THROWS_AS(io::parse_json("{\"schema\": \n tru"), parse_error);
  CHECK_THROWS_WITH(io::parse_json("{\n\n]", "x.json"), Catch::Contains("x.json:3"));
}

TEST_CASE("json: round trip is the identity on random graphs", "[io][json][property]") {
  using Node = PoseNode<Eigen::Vector3d, std::vector<float>>;
  rc::prop("load(save(g)) == g", [](const std::vector<std::pair<int, int>>& raw_links) {
    const int n = *rc::gen::inRange(1, 30);
    MapGraph<Node> g;
    for (int i = 0; i < n; ++i) {
      Node x;
      x.id = *rc::gen::inRange(-1000000, 1000000);
      if (g.contains(x.id)) continue;
      x.position = Eigen::Vector3d(*rc::gen::inRange(-1000, 1000) / 7.0, *rc::gen::inRange(-1000, 1000) / 3.0, 0.5);
      x.heading = *rc::gen::inRange(-314, 314) / 100.0;
      x.stamp = i * 0.37;
      x.descriptor = {0.25f * static_cast<float>(i), -1.0f / 3.0f};
      g.add_node(x);
    }
    for (auto [a, b] : raw_links) {
      const auto ia = static_cast<std::uint32_t>(std::abs(a % static_cast<int>(g.size())));
      const auto ib = static_cast<std::uint32_t>(std::abs(b % static_cast<int>(g.size())));
      if (ia != ib) g.add_link(g.id_at(ia), g.id_at(ib), static_cast<LinkKind>(std::abs((static_cast<long long>(a) + b) % 3)));
    }
    const auto h = io::graph_from_json<Node>(io::parse_json(io::graph_to_json(g).dump()));
    RC_ASSERT(io::graph_to_json(h).dump() == io::graph_to_json(g).dump());
    RC_ASSERT(io::graph_from_json<Node>(io::graph_to_json(g, io::GraphEncoding::objects)).links() == g.links());
    RC_ASSERT(h.size() == g.size());
    RC_ASSERT(h.links() == g.links());
    for (std::uint32_t i = 0; i < g.size(); ++i) {
      RC_ASSERT(h.id_at(i) == g.id_at(i));
      RC_ASSERT(h.node_at(i).position == g.node_at(i).position);
      RC_ASSERT(h.node_at(i).heading == g.node_at(i).heading);
      RC_ASSERT(h.node_at(i).stamp == g.node_at(i).stamp);
      RC_ASSERT(h.node_at(i).descriptor == g.node_at(i).descriptor);
    }
  });
}

TEST_CASE("json: the streaming reader across chunk boundaries, deep nesting, odd numbers", "[io][json]") {
  const auto dir = fs::temp_directory_path() / "regionmem_test_io";
  fs::create_directories(dir);
  const std::string path = (dir / "big.json").string();
  using Node = PoseNode<Eigen::Vector3d, std::vector<float>>;
  MapGraph<Node> g;  // ~4 MB of text: the reader refills its 1 MiB buffer inside tokens
  for (int i = 0; i < 30000; ++i) {
    Node n;
    n.id = 3 * i - 7;
    n.position = Eigen::Vector3d(i / 7.0, -i / 3.0, 1e-5 * i);
    n.heading = i * 1e-7;
    n.stamp = 1e20 + i;
    n.descriptor = {static_cast<float>(i) / 9.0f};
    g.add_node(n);
    if (i > 0) g.add_link(n.id - 3, n.id, LinkKind::odometry);
  }
  io::save_graph(path, g);
  REQUIRE(fs::file_size(path) > (std::size_t{3} << 20));
  auto h = io::load_graph<Node>(path);
  REQUIRE(h.size() == g.size());
  CHECK(h.links() == g.links());
  for (std::uint32_t i = 0; i < g.size(); ++i) {
    REQUIRE(h.node_at(i).position == g.node_at(i).position);
    REQUIRE(h.node_at(i).stamp == g.node_at(i).stamp);
    REQUIRE(h.node_at(i).descriptor == g.node_at(i).descriptor);
  }
  // The next node fits the reserved growth room (25 %): no array of the graph is reallocated
  // (a reallocation would add 30,000 x sizeof(Node) bytes at once).
  const std::size_t bytes = h.memory_bytes();
  Node next;
  next.id = 1000000;
  h.add_node(next);
  CHECK(h.memory_bytes() - bytes < 1000);

  // 200,000 nested arrays in an unknown member: validated without recursion, then ignored.
  std::string deep = "{\"deep\": " + std::string(200000, '[') + std::string(200000, ']') + ", " +
                     io::graph_to_json(MapGraph<Node>()).dump().substr(1);
  std::ofstream(path) << deep;
  CHECK(io::load_graph<Node>(path).size() == 0);
  // Numbers as nlohmann reads them: -0, 1e-400 (underflow: 0), integers beyond 64 bits (doubles).
  std::ofstream(path) << "{\"dimension\": 2, \"links\": [], \"link_kinds\": [], \"fields\": [\"id\", \"x\", \"y\", "
                         "\"heading\", \"stamp\"], \"schema\": \"regionmem.graph/2\", \"nodes\": "
                         "[[-0, 1e-400, -2E+2, 18446744073709551616, 0.5e1]]}";
  const auto odd = io::load_graph<PoseNode2d>(path);
  REQUIRE(odd.size() == 1);
  CHECK(odd.node(0).position == Eigen::Vector2d(0.0, -200.0));
  CHECK(odd.node(0).heading == 18446744073709551616.0);
  CHECK(odd.node(0).stamp == 5.0);
  for (const char* bad : {"01", "1.", "-", "1e", ".5", "+1", "1e400", "NaN", "tru", "\"\\x\""}) {
    INFO(bad);
    std::ofstream(path) << "{\"a\":\n[" << bad << "]}";
    CHECK_THROWS_WITH(io::load_graph<PoseNode2d>(path), Catch::StartsWith(path + ":2: malformed JSON"));
  }
  for (const char* bad : {"", " \n ", "{} {}", "[1, 2] x", "{\"a\" 1}", "{\"a\": [1 2]}", "{\"a\": \"\x01\"}"}) {
    INFO(bad);
    std::ofstream(path) << bad;
    CHECK_THROWS_AS(io::load_graph<PoseNode2d>(path), parse_error);
  }
  std::ofstream(path) << "[1, 2]";
  CHECK_THROWS_WITH(io::load_graph<PoseNode2d>(path), Catch::Contains("document: expected a JSON object"));
  // Escaped and non-ASCII strings are decoded (by nlohmann): the schema written with an escape.
  std::ofstream(path) << "{\"dimension\": 2, \"links\": [], \"nodes\": [], \"sch\\u0065ma\": \"regionmem.graph/1\", \"x\": \"\xc3\xa9\"}";
  CHECK(io::load_graph<PoseNode2d>(path).size() == 0);
  std::ofstream(path) << "{\"x\": \"\xc3\"}";  // invalid UTF-8
  CHECK_THROWS_AS(io::load_graph<PoseNode2d>(path), parse_error);
  fs::remove(path);
}

TEST_CASE("json: the schema constants are the on-disk names; one check, one message shape", "[io][json]") {
  // The files regionmem writes carry exactly these strings: changing one changes a file format.
  CHECK(io::graph_schema == "regionmem.graph/2");
  CHECK(io::graph_schema_v1 == "regionmem.graph/1");
  CHECK(io::clustering_schema == "regionmem.clustering/1");
  CHECK(io::memory_schema == "regionmem.memory/1");
  CHECK(io::mlp_schema == "regionmem.mlp/1");
  CHECK(io::centroid_schema == "regionmem.centroid/1");
  CHECK(io::knn_schema == "regionmem.knn/1");
  CHECK(io::adaptive_schema == "regionmem.adaptive/1");
  CHECK(io::session_schema == "regionmem.session/2");
  CHECK(io::session_schema_v1 == "regionmem.session/1");
  CHECK(io::store_schema == "regionmem.store/2");
  CHECK(io::store_schema_v1 == "regionmem.store/1");
  CHECK(io::replay_schema == "regionmem.replay/1");
  CHECK(io::graph_to_json(MapGraph<PoseNode2d>())["schema"] == "regionmem.graph/2");
  CHECK(io::graph_to_json(MapGraph<PoseNode2d>(), io::GraphEncoding::objects)["schema"] == "regionmem.graph/1");

  // The tree check and the streamed check (load_graph) accept the same names and word their
  // refusals the same way: the schema found, the document kind, every schema accepted.
  const std::initializer_list<std::string_view> graph = {io::graph_schema, io::graph_schema_v1};
  CHECK(io::check_schema({{"schema", "regionmem.graph/1"}}, "graph", graph) == io::graph_schema_v1);
  CHECK(io::check_schema({{"schema", "regionmem.graph/2"}}, "graph", graph) == io::graph_schema);
  const std::string want = "expected the graph schema \"regionmem.graph/2\" or \"regionmem.graph/1\"";
  CHECK_THROWS_WITH(io::check_schema({{"schema", "regionmem.graph/7"}}, "graph", graph),
                    "document schema is \"regionmem.graph/7\", " + want);
  CHECK_THROWS_WITH(io::check_schema(nlohmann::json::object(), "graph", graph), "document has no \"schema\" string, " + want);
  CHECK_THROWS_WITH(io::check_schema({{"schema", 7}}, "graph", graph),
                    "document has no \"schema\" string (it is 7), " + want);
  CHECK_THROWS_WITH(io::check_schema(nlohmann::json::array(), "graph", graph),
                    "document: expected a JSON object of the graph schema \"regionmem.graph/2\" or \"regionmem.graph/1\"");
  CHECK_THROWS_WITH(io::check_schema({{"schema", "x"}}, "predictor", {io::mlp_schema, io::centroid_schema, io::knn_schema}),
                    "document schema is \"x\", expected the predictor schema \"regionmem.mlp/1\", "
                    "\"regionmem.centroid/1\" or \"regionmem.knn/1\"");
  const auto dir = fs::temp_directory_path() / "regionmem_test_io_schema";
  fs::create_directories(dir);
  const std::string path = (dir / "g.json").string();
  for (const std::string doc : {R"({"schema": "regionmem.graph/7"})", R"({"links": []})", R"({"schema": 7})", "[1]"}) {
    const nlohmann::json j = nlohmann::json::parse(doc);
    std::string tree;
    try {
      (void)io::check_schema(j, "graph", graph);
    } catch (const format_error& e) {
      tree = e.what();
    }
    REQUIRE(!tree.empty());
    std::ofstream(path) << doc;
    CHECK_THROWS_WITH(io::load_graph<PoseNode2d>(path), path + ": " + tree);
    CHECK_THROWS_WITH(io::graph_from_json<PoseNode2d>(j), tree);
  }
  fs::remove_all(dir);
}

TEST_CASE("json: atomic file write replaces the file whole", "[io][json]") {
  const auto dir = fs::temp_directory_path() / "regionmem_test_io";
  fs::create_directories(dir);
  const std::string path = (dir / "g.json").string();
  io::write_json_file(path, nlohmann::json{{"schema", "x"}, {"v", 1}});
  io::write_json_file(path, nlohmann::json{{"schema", "x"}, {"v", 2}});
  CHECK(io::read_json_file(path)["v"] == 2);
  for (const auto& e : fs::directory_iterator(dir))  // no temporary file is left behind
    CHECK(e.path().filename().string() == "g.json");
  CHECK_THROWS_AS(io::write_json_file((dir / "no" / "such" / "dir.json").string(), nlohmann::json{}), io_error);
  CHECK_THROWS_AS(io::read_json_file((dir / "missing.json").string()), io_error);
  fs::remove_all(dir);
}

TEST_CASE("pose index: matches equal brute force", "[eval][property]") {
  rc::prop("PoseIndex::matches == brute force", [] {
    const int n = *rc::gen::inRange(1, 120);
    eval::PoseIndex<std::int64_t> idx(5.0);
    std::vector<eval::PoseIndex<std::int64_t>::Entry> all;
    for (int i = 0; i < n; ++i) {
      Eigen::Vector2d p(*rc::gen::inRange(-400, 400) / 10.0, *rc::gen::inRange(-400, 400) / 10.0);
      const double h = *rc::gen::inRange(-314, 315) / 100.0;
      idx.insert(i, p, h, i);
      all.push_back({i, p, h, static_cast<double>(i)});
    }
    const Eigen::Vector2d q(*rc::gen::inRange(-400, 400) / 10.0, *rc::gen::inRange(-400, 400) / 10.0);
    const double qh = *rc::gen::inRange(-314, 315) / 100.0;
    eval::PoseMatchRule rule;
    const auto got = idx.matches(q, qh, n + 5.0, rule);
    std::size_t expect = 0;
    for (const auto& e : all)
      expect += (e.position - q).norm() <= 5.0 && (n + 5.0) - e.stamp > 10.0 &&
                eval::angle_difference(e.heading, qh) <= 20.0 * std::acos(-1.0) / 180.0;
    RC_ASSERT(got.size() == expect);
    for (std::size_t i = 1; i < got.size(); ++i)
      RC_ASSERT((got[i - 1].position - q).norm() <= (got[i].position - q).norm());
  });
  CHECK(eval::angle_difference(3.1, -3.1) == Approx(2 * std::acos(-1.0) - 6.2));
  CHECK_THROWS_AS(eval::PoseIndex<int>(0.0), invalid_argument);
}

TEST_CASE("synthetic town: deterministic, closed loops, valid graph", "[eval]") {
  const auto a = eval::synthetic_town(7), b = eval::synthetic_town(7), c = eval::synthetic_town(8);
  REQUIRE(a.pose_count() == b.pose_count());
  CHECK(a.sessions[0].poses.back().position == b.sessions[0].poses.back().position);
  CHECK((a.pose_count() != c.pose_count() || a.sessions[0].poses[500].position != c.sessions[0].poses[500].position));
  const auto one_hz = eval::subsample(a, 1.0);
  CHECK(one_hz.pose_count() == (a.pose_count() + 9) / 10);
  const auto g = eval::build_trajectory_graph(one_hz.sessions[0]);
  std::size_t proximity = 0;
  for (const auto& l : g.links()) proximity += l.kind == LinkKind::proximity;
  CHECK(g.size() > 500);
  CHECK(proximity > 50);  // the final circuit repeats the first: same-direction revisits
  eval::SyntheticTownParams bad;
  bad.blocks_x = 1;
  CHECK_THROWS_AS(eval::synthetic_town(bad), invalid_argument);
}
