// Reading options from JSON through a visitor over their numeric fields, so a
// struct lists its fields once for both directions.
#pragma once

#include <string>
#include <string_view>
#include <type_traits>

#include "absl/status/status.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::common {

// Sets the field named `key` among those for_each(f) passes to f(name, field).
// NotFound if none has that name; InvalidArgument if `value` is not a number.
// `what` names the options in messages ("learner", "train").
template <typename ForEach>
absl::Status AssignJsonNumber(ForEach&& for_each, const std::string& key, const nlohmann::json& value,
                          std::string_view what) {
  bool known = false;
  absl::Status status;
  for_each([&](const char* name, auto& field) {
    if (key != name) return;
    known = true;
    if (!value.is_number()) {
      status = absl::InvalidArgumentError(fmt::format("{} option {} must be a number", what, key));
    } else {
      field = value.get<std::decay_t<decltype(field)>>();
    }
  });
  if (!known) return absl::NotFoundError(fmt::format("unknown {} option '{}'", what, key));
  return status;
}

}  // namespace desac::common
