// Reading options from JSON through a visitor over their fields, so a struct
// lists its fields once for both directions.
#pragma once

#include <cmath>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>

#include "absl/status/status.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::common {
namespace internal {

// *field = value if value is a number with no fraction within the field's range.
template <typename Field>
bool AssignWholeNumber(const nlohmann::json& value, Field* field) {
  using Limits = std::numeric_limits<Field>;
  if (value.is_number_unsigned()) {
    const uint64_t v = value.get<uint64_t>();
    if (v > static_cast<uint64_t>(Limits::max())) return false;
    *field = static_cast<Field>(v);
    return true;
  }
  if (value.is_number_integer()) {  // negative
    const int64_t v = value.get<int64_t>();
    if (std::is_unsigned_v<Field> || v < static_cast<int64_t>(Limits::min())) return false;
    *field = static_cast<Field>(v);
    return true;
  }
  if (!value.is_number_float()) return false;
  const double v = value.get<double>();
  // Below 2^63 (and -2^63 or more) every double with no fraction is exact in int64_t.
  if (!std::isfinite(v) || v != std::floor(v) || v < -9223372036854775808.0 || v >= 9223372036854775808.0) {
    return false;
  }
  nlohmann::json whole = static_cast<int64_t>(v);
  if (v >= 0) whole = static_cast<uint64_t>(v);
  return AssignWholeNumber(whole, field);
}

}  // namespace internal

// Sets the field named `key` among those for_each(f) passes to f(name, field):
// a bool takes true or false; an integer takes a number with no fraction that
// fits the field (256.0 is 256, 256.7 is refused); a float takes any number.
// NotFound if no field has that name; InvalidArgument naming the option
// otherwise. `what` names the options in messages ("learner", "train").
template <typename ForEach>
absl::Status AssignJsonField(ForEach&& for_each, const std::string& key, const nlohmann::json& value,
                             std::string_view what) {
  bool known = false;
  absl::Status status;
  for_each([&](const char* name, auto& field) {
    if (key != name) return;
    known = true;
    using Field = std::decay_t<decltype(field)>;
    if constexpr (std::is_same_v<Field, bool>) {
      if (!value.is_boolean()) {
        status = absl::InvalidArgumentError(fmt::format("{} option {} must be true or false", what, key));
      } else {
        field = value.get<bool>();
      }
    } else if constexpr (std::is_integral_v<Field>) {
      if (!internal::AssignWholeNumber(value, &field)) {
        const std::string range = sizeof(Field) < 8 || std::is_unsigned_v<Field>
                                      ? fmt::format(" in [{}, {}]", std::numeric_limits<Field>::min(),
                                                    std::numeric_limits<Field>::max())
                                      : "";
        status = absl::InvalidArgumentError(
            fmt::format("{} option {} must be a whole number{}, got {}", what, key, range, value.dump()));
      }
    } else {
      if (!value.is_number()) {
        status = absl::InvalidArgumentError(fmt::format("{} option {} must be a number", what, key));
      } else {
        field = value.get<Field>();
      }
    }
  });
  if (!known) return absl::NotFoundError(fmt::format("unknown {} option '{}'", what, key));
  return status;
}

}  // namespace desac::common
