// SPDX-License-Identifier: BSD-3-Clause
// regionmem: the io::replay_schema report of a replay (eval/replay.hpp), the one writer that
// regionmem-replay and the Python bindings share. replay_result_json() gives the fields every
// replay report has; a caller adds its own (the CLI: protocol_sample, parameters, ...).
// online_json() adds the online protocol's fields (eval/online.hpp), gardens_point_result_json()
// writes the GardensPoint replay's whole report (eval/gardens_point_replay.hpp).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "regionmem/clustering/scattering_clusterer.hpp"
#include "regionmem/eval/gardens_point_replay.hpp"
#include "regionmem/eval/online.hpp"
#include "regionmem/eval/protocols.hpp"
#include "regionmem/eval/replay.hpp"
#include "regionmem/io/schemas.hpp"

REGIONMEM_BEGIN_NAMESPACE
namespace eval {

/// A row's rehearsal (eval/rehearsal.hpp): whether it ran, the pairs compared, weight updates,
/// merges, the lowest similarity compared, the most WM nodes with a weight > 0 after a step.
[[nodiscard]] inline nlohmann::json rehearsal_json(const PolicyRun& p) {
  const RehearsalTally& t = p.rehearsals;
  if (!p.rehearsal) return {{"ran", false}};
  return {{"ran", true},
          {"rule",
           "RTAB-Map Memory::rehearsal and Memory::rehearsalMerge (Mem/RehearsalSimilarity 0.6, "
           "RGBD/LinearUpdate 0.1 m, RGBD/AngularUpdate 0.1 rad)"},
          {"weight_to_rule",
           t.weight_to_previous ? "previous: Memory::rehearsalMerge at fa31aff" : "new: an older Memory::rehearsal"},
          {"weight_to", t.weight_to_previous ? "previous" : "new"},
          {"pairs_compared", t.compared},
          {"weight_updates", t.weight_updates},
          {"merges", t.merges},
          {"lowest_similarity", t.compared ? nlohmann::json(t.lowest_similarity) : nlohmann::json()},
          {"max_weighted_wm", t.max_weighted_wm}};
}

/// One policy's row of a replay_schema report.
[[nodiscard]] inline nlohmann::json policy_run_json(const PolicyRun& p) {
  const std::vector<bool> det = p.event_detected;
  return {{"events_detected", p.events_detected},
          {"closures_accepted", p.closures_accepted},
          {"false_accepts", p.false_accepts},
          {"mean_wm_size", p.mean_wm_size},
          {"max_wm_size", p.max_wm_size},
          {"candidates_compared", p.candidates_compared},
          {"us_per_step_p50", p.us_per_step_p50},
          {"us_per_step_p99", p.us_per_step_p99},
          {"event_detected", det},
          {"wm_hit_events", p.wm_hit_events},
          {"correct_closures", p.correct_closures},
          {"closure_share_of_unbounded",
           p.closure_share_of_unbounded < 0 ? nlohmann::json() : nlohmann::json(p.closure_share_of_unbounded)},
          {"false_accept_distance_m", {{"median", p.false_accept_median_m}, {"max", p.false_accept_max_m}}},
          {"false_accepts_beyond_15m", p.false_accepts_beyond_15m},
          {"retrieved_per_step", p.retrieved_per_step},
          {"loads_per_step", {{"mean", p.retrieved_per_step}, {"p95", p.loads_p95}, {"max", p.loads_max}}},
          {"loads_total", p.loads_total},
          {"max_loads", p.max_loads},
          {"predictor_top1", p.predictor_top1 < 0 ? nlohmann::json() : nlohmann::json(p.predictor_top1)},
          {"rehearsal", rehearsal_json(p)}};
}

/// The fields of a replay_schema report that come from the result: schema, trajectory,
/// appearance, nodes, wm_size, ground_truth_events, policies (by name), events, regions,
/// training_samples, training_seconds, predictor_top1, predictor, model_samples.
[[nodiscard]] inline nlohmann::json replay_result_json(const ReplayResult& r, std::size_t wm_size) {
  nlohmann::json j;
  j["schema"] = io::replay_schema;
  j["trajectory"] = r.trajectory;
  j["appearance"] = r.appearance;
  j["nodes"] = r.nodes.size();
  j["wm_size"] = wm_size;
  j["ground_truth_events"] = r.ground_truth.events.size();
  nlohmann::json pol = nlohmann::json::object();
  for (const auto& p : r.policies) pol[p.name] = policy_run_json(p);
  j["policies"] = pol;
  nlohmann::json evs = nlohmann::json::array();
  for (const auto& e : r.ground_truth.events)
    evs.push_back(
        {{"first_node", e.first}, {"last_node", e.last}, {"matched_nodes", e.matched}, {"session", e.session}});
  j["events"] = evs;
  j["regions"] = r.regions;
  j["training_samples"] = r.training_samples;
  j["training_seconds"] = r.training_seconds;
  j["predictor_top1"] = r.exploration_top1;
  j["predictor"] = r.predictor;
  j["model_samples"] = r.model_samples;
  return j;
}

/// The report fields of the online protocol (on top of replay_result_json(r.replay, ...)):
/// "predictor", "protocol_sample" and parameters.protocol of OnlineProtocol, parameters.continual / parameters.continual
/// (into j["parameters"], created if absent) and "online" (the model's cost per policy).
inline void add_online_json(nlohmann::json& j, const OnlineResult& r, const OnlineParams& p) {
  j["predictor"] = OnlineProtocol::predictor;
  j["protocol_sample"] = OnlineProtocol::label;
  j["parameters"]["protocol"] = OnlineProtocol::name;
  j["parameters"]["continual"] = {{"budget", p.continual.budget},           {"k", p.continual.k},
                                  {"temperature", p.continual.temperature}, {"standardize", p.continual.standardize},
                                  {"learn_delay", p.learn_delay},           {"refresh_every", p.refresh_every}};
  nlohmann::json cj = nlohmann::json::object();
  for (const auto& c : r.cost)
    cj[c.policy] = {{"top1", c.top1},
                    {"top1_nodes", c.top1_nodes},
                    {"add_us_mean", c.add_us_mean},
                    {"refresh_us_p50", c.refresh_us_p50},
                    {"refresh_us_p99", c.refresh_us_p99},
                    {"add_keyframe_us_p50", c.add_keyframe_us_p50},
                    {"stored_samples", c.stored_samples},
                    {"model_bytes", c.model_bytes},
                    {"model_regions", c.model_regions}};
  j["online"] = cj;
}

/// The replay_schema report of a GardensPoint replay of walk `session` against the map walk
/// `map_walk` with `prm`; `mlp`: the predictor was the paper's head (else the default model).
[[nodiscard]] inline nlohmann::json gardens_point_result_json(const GardensPointResult& r,
                                                              const GardensPointParams& prm,
                                                              const std::string& map_walk, const std::string& session,
                                                              bool mlp) {
  nlohmann::json j;
  j["schema"] = io::replay_schema;
  j["trajectory"] = "gardens_point/" + session;
  j["appearance"] = GardensPointProtocol::name;  // the appearance is the protocol's data
  j["map"] = map_walk;
  j["session"] = session;
  j["nodes"] = r.map_images + r.walk_images;
  j["wm_size"] = prm.wm_size;
  j["ground_truth_events"] = 1;
  nlohmann::json pol = nlohmann::json::object();
  for (const auto& g : r.policies) {
    const auto& p = g.run;
    nlohmann::json images = nlohmann::json::array();
    for (const auto& im : g.images)
      images.push_back({{"best", im.best},
                        {"similarity", im.best_similarity},
                        {"best_true", im.best_true},
                        {"match_in_wm", im.match_in_wm},
                        {"accepted", im.accepted}});
    nlohmann::json row = policy_run_json(p);
    row["wm_top1_true"] = g.wm_top1_true;
    if (g.nodes_added != g.images.size()) row["nodes_added"] = g.nodes_added;  // absent: one per walk image
    row["images"] = std::move(images);
    pol[p.name] = std::move(row);
  }
  j["policies"] = pol;
  j["regions"] = r.regions;
  j["training_samples"] = r.training_samples;
  j["training_seconds"] = r.training_seconds;
  j["predictor_top1"] = r.predictor_top1;
  j["predictor"] = mlp ? "mlp (the paper's head)"
                       : "default (predict/adaptive.hpp: per-region nearest neighbours within a fixed "
                         "budget of samples, adapting to the walk's condition without labels)";
  j["parameters"] = {
      {"protocol", to_string(GardensPointProtocol::replay_protocol)},
      {"seed", prm.seed},
      {"stm_size", prm.stm_size},
      {"acceptance",
       {{"min_similarity", prm.similarity_threshold},
        {"verification", "none: cosine similarity of L2-normalised embeddings only"}}},
      {"ground_truth_rule", {{"match_window_images", prm.match_window}}},
      {"metres_per_unit", prm.metres_per_unit},
      {"clustering",
       {{"desired_cardinality", prm.scattering.desired_cardinality},
        {"mesh_shape_factor", prm.scattering.mesh_shape_factor},
        {"radius_upper_bound", "inf"},
        {"mode", std::string(clustering::to_string(prm.scattering.mode))}}},
      {"training",
       {{"mlp_hidden", prm.mlp.hidden}, {"mlp_max_epochs", prm.mlp.max_epochs}, {"ema_alpha", prm.ema_alpha}}},
      {"odometry",
       {{"heading_noise_rad_per_sqrt_m", prm.odometry_heading_noise}, {"scale_noise", prm.odometry_scale_noise}}}};
  return j;
}

}  // namespace eval
REGIONMEM_END_NAMESPACE
