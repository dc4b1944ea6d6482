#include "job/train_status.h"

#include <type_traits>

#include "nlohmann/json.hpp"

namespace desac::job {

nlohmann::json MetricsRow(const TrainProgress& p) {
  nlohmann::json row = nlohmann::json::object();
  ForEachMetricsField(p, [&](const char* name, const auto& field) { row[name] = field; });
  return row;
}

TrainProgress ProgressFromMetricsRow(const nlohmann::json& row) {
  TrainProgress p;
  ForEachMetricsField(p, [&](const char* name, auto& field) {
    if (row.is_object() && row.contains(name) && row.at(name).is_number()) {
      field = row.at(name).get<std::decay_t<decltype(field)>>();
    }
  });
  return p;
}

void to_json(nlohmann::json& j, const TrainStatus& s) {
  j = nlohmann::json::object();
  ForEachStatusField(s, [&](const char* name, const auto& field) { j[name] = field; });
}

}  // namespace desac::job
