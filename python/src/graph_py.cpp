// SPDX-License-Identifier: BSD-3-Clause
// regionmem's Python bindings: LinkKind, RegionChanges, the map graph and the scattering clusterer
// over 2-D and 3-D pose nodes (Graph2d / Clusterer2d, Graph3d / Clusterer3d), with their JSON.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "bindings.hpp"
#include "numpy_py.hpp"
#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/graph/map_graph.hpp"
#include "regionmem/io/clustering_json.hpp"
#include "regionmem/io/json.hpp"
#include "regionmem/region_memory.hpp"  // detail::predictor_ready / append_changes_to

namespace regionmem_py {
namespace {

template <class Node>
using GraphClass = py::class_<rm::MapGraph<Node>, std::shared_ptr<rm::MapGraph<Node>>>;
template <class Node>
using ClustererClass = py::class_<rm::clustering::ScatteringClusterer<rm::MapGraph<Node>>,
                                  std::shared_ptr<rm::clustering::ScatteringClusterer<rm::MapGraph<Node>>>>;

/// A position of the node type from a 1-D array of its dimension.
template <class Node>
rm::node_position_t<Node> position_from(const DoubleIn& a) {
  using P = rm::node_position_t<Node>;
  constexpr int dim = P::RowsAtCompileTime;
  if (a.ndim() != 1 || a.shape(0) != dim)
    throw rm::invalid_argument("position: expected " + std::to_string(dim) + " coordinates");
  P p;
  for (int i = 0; i < dim; ++i) p[i] = a.at(i);
  return p;
}

void bind_changes(py::module_& m) {
  py::enum_<rm::LinkKind>(m, "LinkKind")
      .value("odometry", rm::LinkKind::odometry)
      .value("loop_closure", rm::LinkKind::loop_closure)
      .value("proximity", rm::LinkKind::proximity);

  py::class_<rm::RegionChanges<Id>>(m, "RegionChanges", "What a clusterer call changed.")
      .def_property_readonly("created", [](const rm::RegionChanges<Id>& c) { return c.created; })
      .def_property_readonly(
          "assigned",
          [](const rm::RegionChanges<Id>& c) {
            py::list l;
            for (const auto& a : c.assigned) l.append(py::make_tuple(a.node, a.region));
            return l;
          },
          "[(node, region)] nodes placed for the first time")
      .def_property_readonly(
          "moved",
          [](const rm::RegionChanges<Id>& c) {
            py::list l;
            for (const auto& a : c.moved) l.append(py::make_tuple(a.node, a.from, a.to));
            return l;
          },
          "[(node, from, to)] nodes that changed region")
      .def_property_readonly("removed", [](const rm::RegionChanges<Id>& c) { return c.removed; })
      .def("empty", &rm::RegionChanges<Id>::empty)
      .def("__repr__", [](const rm::RegionChanges<Id>& c) {
        return "RegionChanges(created=" + std::to_string(c.created.size()) +
               ", assigned=" + std::to_string(c.assigned.size()) + ", moved=" + std::to_string(c.moved.size()) +
               ", removed=" + std::to_string(c.removed.size()) + ")";
      });
}

template <class Node>
void bind_graph_edits(GraphClass<Node>& g) {
  using G = rm::MapGraph<Node>;
  constexpr int dim = rm::node_position_t<Node>::RowsAtCompileTime;
  const auto pos_of = [](const DoubleIn& a) { return position_from<Node>(a); };
  g.def(
      "add_node",
      [pos_of](G& self, Id id, const DoubleIn& position, double heading, double stamp) {
        Node n;
        n.id = id;
        n.position = pos_of(position);
        n.heading = heading;
        n.stamp = stamp;
        self.add_node(n);
      },
      py::arg("id"), py::arg("position"), py::arg("heading") = 0.0, py::arg("stamp") = 0.0,
      "Adds a node; ValueError for a duplicate id or a non-finite pose (the graph is unchanged).");
  g.def(
      "add_nodes",
      [](G& self, const IdIn& ids, const DoubleIn& positions, std::optional<DoubleIn> headings,
         std::optional<DoubleIn> stamps) {
        check_matrix(positions, "add_nodes: positions");
        const auto n = ids.ndim() == 1 ? ids.shape(0) : -1;
        if (n < 0 || positions.shape(0) != n || positions.shape(1) != dim)
          throw rm::invalid_argument("add_nodes: ids (N,) and positions (N, " + std::to_string(dim) + ") do not match");
        if ((headings && (headings->ndim() != 1 || headings->shape(0) != n)) ||
            (stamps && (stamps->ndim() != 1 || stamps->shape(0) != n)))
          throw rm::invalid_argument("add_nodes: headings / stamps must be (N,)");
        const std::size_t before = self.size();
        try {
          for (py::ssize_t i = 0; i < n; ++i) {
            Node node;
            node.id = ids.at(i);
            for (int k = 0; k < dim; ++k) node.position[k] = positions.at(i, k);
            if (headings) node.heading = headings->at(i);
            if (stamps) node.stamp = stamps->at(i);
            self.add_node(node);
          }
        } catch (...) {
          while (self.size() > before) self.undo_add_node();
          throw;
        }
      },
      py::arg("ids"), py::arg("positions"), py::arg("headings") = py::none(), py::arg("stamps") = py::none(),
      "Adds N nodes at once (all or none).");
  g.def(
      "add_link", [](G& self, Id a, Id b, rm::LinkKind k) { return self.add_link(a, b, k); }, py::arg("a"),
      py::arg("b"), py::arg("kind") = rm::LinkKind::odometry,
      "Adds a link a-b; False (nothing changed) when they are already linked. ValueError for an "
      "unknown id or a self-link.");
  g.def(
      "remove_link", [](G& self, Id a, Id b) { return self.remove_link(a, b).kind; }, py::arg("a"), py::arg("b"),
      "Removes the link a-b (e.g. a rejected loop closure) and returns its LinkKind. ValueError for an unknown or "
      "removed end or when there is no link a-b (nothing changed). Then tell the clusterer "
      "(Clusterer.remove_link).");
  g.def(
      "remove_node",
      [](G& self, Id id) {
        const auto r = self.remove_node(id);
        py::list out;
        for (const auto& nb : r.links(self)) out.append(py::make_tuple(nb.id, nb.kind));
        return out;
      },
      py::arg("id"),
      "Removes a node and its links; its id is retired, its index stays reserved (len() counts it). Returns its "
      "former links [(neighbour id, LinkKind)]; pass the neighbour ids to Clusterer.remove_node. ValueError for an "
      "unknown or removed id (nothing changed).");
}

template <class Node>
void bind_graph_queries(GraphClass<Node>& g) {
  using G = rm::MapGraph<Node>;
  constexpr int dim = rm::node_position_t<Node>::RowsAtCompileTime;
  g.def("__len__", &G::size);
  g.def_property_readonly("link_count", &G::link_count);
  g.def_property_readonly("live_count", &G::live_count, "Nodes not removed (len() counts removed ones too).");
  g.def("__contains__", [](const G& self, Id id) { return self.contains(id); });
  g.def(
      "contains", [](const G& self, Id id) { return self.contains(id); }, py::arg("id"));
  g.def(
      "linked", [](const G& self, Id a, Id b) { return self.linked(a, b); }, py::arg("a"), py::arg("b"));
  g.def(
      "degree", [](const G& self, Id id) { return self.degree(id); }, py::arg("id"));
  g.def(
      "neighbors",
      [](const G& self, Id id) {
        py::list out;
        for (const auto& nb : self.neighbors(id)) out.append(py::make_tuple(nb.id, nb.kind));
        return out;
      },
      py::arg("id"), "[(neighbour id, LinkKind)] in the order the links were added.");
  g.def(
      "ids",
      [](const G& self) {
        py::array_t<Id> out(static_cast<py::ssize_t>(self.size()));
        for (std::size_t i = 0; i < self.size(); ++i)
          out.mutable_at(static_cast<py::ssize_t>(i)) = self.id_at(static_cast<typename G::index_type>(i));
        return out;
      },
      "Node ids in insertion order, int64 (N,).");
  g.def(
      "positions",
      [](const G& self) {
        py::array_t<double> out({static_cast<py::ssize_t>(self.size()), static_cast<py::ssize_t>(dim)});
        const auto nodes = self.nodes();
        for (std::size_t i = 0; i < nodes.size(); ++i)
          for (int k = 0; k < dim; ++k) out.mutable_at(static_cast<py::ssize_t>(i), k) = nodes[i].position[k];
        return out;
      },
      "Node positions in insertion order, float64 (N, dim).");
  g.def(
      "position",
      [](const G& self, Id id) {
        return to_numpy(std::vector<double>(self.position(id).data(), self.position(id).data() + dim));
      },
      py::arg("id"));
  g.def(
      "links",
      [](const G& self) {
        const auto links = self.links();
        py::array_t<Id> ends({static_cast<py::ssize_t>(links.size()), py::ssize_t{2}});
        py::array_t<std::uint8_t> kinds(static_cast<py::ssize_t>(links.size()));
        for (std::size_t i = 0; i < links.size(); ++i) {
          ends.mutable_at(static_cast<py::ssize_t>(i), 0) = links[i].a;
          ends.mutable_at(static_cast<py::ssize_t>(i), 1) = links[i].b;
          kinds.mutable_at(static_cast<py::ssize_t>(i)) = static_cast<std::uint8_t>(links[i].kind);
        }
        return py::make_tuple(ends, kinds);
      },
      "Every link once: (ends int64 (L, 2), kinds uint8 (L,), values of LinkKind).");
}

template <class Node>
void bind_graph_io(GraphClass<Node>& g) {
  using G = rm::MapGraph<Node>;
  g.def(
      "to_json", [](const G& self) { return rm::io::graph_to_json(self).dump(); },
      "The graph as a regionmem.graph/2 document (str).");
  g.def_static(
      "from_json",
      [](const std::string& t) { return std::make_shared<G>(rm::io::graph_from_json<Node>(rm::io::parse_json(t))); },
      py::arg("text"));
  g.def(
      "save",
      [](const G& self, const std::string& path) { rm::io::write_json_file(path, rm::io::graph_to_json(self)); },
      py::arg("path"));
  g.def_static(
      "load",
      [](const std::string& path) {
        return std::make_shared<G>(rm::io::graph_from_json<Node>(rm::io::read_json_file(path)));
      },
      py::arg("path"));
}

template <class Node>
void bind_clusterer_edits(ClustererClass<Node>& c) {
  using G = rm::MapGraph<Node>;
  using C = rm::clustering::ScatteringClusterer<G>;
  c.def(py::init([](std::shared_ptr<G> graph, double desired_cardinality, double mesh_shape_factor,
                    double radius_upper_bound, const std::string& mode, double epsilon) {
          rm::clustering::ScatteringParams p;
          p.desired_cardinality = desired_cardinality;
          p.mesh_shape_factor = mesh_shape_factor;
          p.radius_upper_bound = radius_upper_bound;
          p.mode = rm::clustering::clustering_mode_from_string(mode);
          p.epsilon = epsilon;
          return std::make_shared<C>(*graph, p);
        }),
        py::arg("graph"), py::kw_only(), py::arg("desired_cardinality") = 30.0, py::arg("mesh_shape_factor") = 1.0,
        py::arg("radius_upper_bound") = 40.0, py::arg("mode") = "static", py::arg("epsilon") = 1e-9,
        py::keep_alive<1, 2>());
  c.def("add_node", &C::add_node, py::arg("id"),
        "Clusters a node already in the graph with its links to earlier nodes; returns RegionChanges.");
  c.def(
      "add_nodes",
      [](C& self, const IdIn& ids) {
        if (ids.ndim() != 1) throw rm::invalid_argument("add_nodes: ids must be 1-D");
        rm::RegionChanges<Id> all;
        for (py::ssize_t i = 0; i < ids.shape(0); ++i) rm::detail::append_changes_to(all, self.add_node(ids.at(i)));
        return all;
      },
      py::arg("ids"),
      "Clusters the nodes one after the other (each as add_node); returns the concatenated changes. "
      "On an error the nodes before the failing one stay clustered.");
  c.def("add_link", &C::add_link, py::arg("a"), py::arg("b"),
        "Reports a loop-closure link a-b already added to the graph; returns RegionChanges.");
  c.def("remove_link", &C::remove_link, py::arg("a"), py::arg("b"),
        "After Graph.remove_link(a, b): drops the link from the statistics and splits a region it held "
        "together; returns RegionChanges. ValueError (an unknown end, the graph still links a-b, the link was "
        "never counted), nothing changed.");
  c.def(
      "remove_node",
      [](C& self, Id id, const std::vector<Id>& former_neighbors) { return self.remove_node(id, former_neighbors); },
      py::arg("id"), py::arg("former_neighbors"),
      "After Graph.remove_node(id) (its former neighbour ids): the node leaves its region, which splits if it "
      "is no longer connected; returns RegionChanges. ValueError, nothing changed.");
  c.def(
      "merge_nodes",
      [](C& self, Id from, Id into, const std::vector<Id>& former_neighbors, const std::vector<Id>& gained) {
        return self.merge_nodes(from, into, former_neighbors, gained);
      },
      py::arg("from_id"), py::arg("into"), py::arg("former_neighbors"), py::arg("gained"),
      "RTAB-Map's rehearsal merge, after the graph made it (Graph.add_link(into, g) for every gained node g, "
      "then Graph.remove_node(from_id) returning former_neighbors): gained links enter the statistics, then "
      "from_id leaves as remove_node does; returns RegionChanges. ValueError, nothing changed.");
}

template <class Node>
void bind_clusterer_queries(ClustererClass<Node>& c) {
  using G = rm::MapGraph<Node>;
  using C = rm::clustering::ScatteringClusterer<G>;
  constexpr int dim = rm::node_position_t<Node>::RowsAtCompileTime;
  c.def("region_of", &C::region_of, py::arg("id"));
  c.def(
      "labels",
      [](const C& self) {
        const G& gr = self.graph();
        py::array_t<std::int64_t> out(static_cast<py::ssize_t>(gr.size()));
        for (std::size_t i = 0; i < gr.size(); ++i) {
          const Id id = gr.id_at(static_cast<typename G::index_type>(i));
          out.mutable_at(static_cast<py::ssize_t>(i)) =
              self.contains(id) ? static_cast<std::int64_t>(self.region_of(id)) : -1;
        }
        return out;
      },
      "Region of every graph node in insertion order (int64 (N,); -1 for a node not clustered).");
  c.def("contains", &C::contains, py::arg("id"));
  c.def_property_readonly(
      "regions", [](const C& self) { return to_numpy(self.regions()); }, "Ids of the non-empty regions, ascending.");
  c.def_property_readonly("region_count", &C::region_count);
  c.def_property_readonly("node_count", &C::node_count);
  c.def_property_readonly("next_region", &C::next_region);
  c.def(
      "members",
      [](const C& self, rm::RegionId r) {
        const auto m = self.members(r);
        return ids_to_numpy(std::vector<Id>(m.begin(), m.end()));
      },
      py::arg("region"));
  c.def(
      "centroid",
      [](const C& self, rm::RegionId r) {
        const auto p = self.centroid(r);
        return to_numpy(std::vector<double>(p.data(), p.data() + dim));
      },
      py::arg("region"));
  c.def("mesh", &C::mesh, py::arg("region"));
  c.def("scattering", &C::scattering, py::arg("region"));
  c.def("equivalent_radius", &C::equivalent_radius, py::arg("region"));
  c.def_property_readonly("global_mesh", &C::global_mesh);
  c.def_property_readonly("threshold", &C::threshold);
  c.def_property_readonly("default_scattering", &C::default_scattering);
  c.def_property_readonly("mode",
                          [](const C& self) { return std::string(rm::clustering::to_string(self.params().mode)); });
  c.def(
      "to_json", [](const C& self) { return rm::io::clustering_to_json(self).dump(); },
      "The regions as a regionmem.clustering/1 document (str).");
  c.def(
      "save", [](const C& self, const std::string& path) { rm::io::save_clustering(path, self); }, py::arg("path"));
  c.def_static(
      "load",
      [](const std::string& path, std::shared_ptr<G> graph) {
        return std::make_shared<C>(rm::io::load_clustering(path, *graph));
      },
      py::arg("path"), py::arg("graph"), py::keep_alive<0, 2>(),
      "Reads regions written by save() over `graph` (which must hold the same nodes and links).");
}

template <class Node>
void bind_graph(py::module_& m, const char* name, const char* cname) {
  using G = rm::MapGraph<Node>;
  py::class_<G, std::shared_ptr<G>> g(m, name);
  g.doc() = "The map graph over pose nodes (id, position, heading, stamp) with links by kind.";
  g.def(py::init<>());
  bind_graph_edits<Node>(g);
  bind_graph_queries<Node>(g);
  bind_graph_io<Node>(g);
  ClustererClass<Node> c(m, cname);
  c.doc() = "The scattering clusterer (paper §3) over a graph (kept alive by the clusterer).";
  bind_clusterer_edits<Node>(c);
  bind_clusterer_queries<Node>(c);
}

}  // namespace

void bind_graphs(py::module_& m) {
  bind_changes(m);
  bind_graph<rm::PoseNode2d>(m, "Graph2d", "Clusterer2d");
  bind_graph<rm::PoseNode3d>(m, "Graph3d", "Clusterer3d");
}

}  // namespace regionmem_py
