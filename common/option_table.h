// One table per options struct: each field once, with its JSON key, its flag,
// its help and its valid range, visited by a function of the struct
// (ForEach...Option(options, f) calls f(info, field) for every field). The
// table drives the JSON reader and writer, the range checks of Validate and
// the flags of the commands that train, so an option is one line plus its
// use, and a flag gives exactly what the same key in a --config file gives.
#pragma once

#include <cmath>
#include <limits>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::common {

struct OptionInfo {
  const char* key;             // in its JSON object
  const char* flag = nullptr;  // "--name" of `desac train` and `desac learner`; nullptr: --config only
  const char* help = nullptr;  // the flag's help
  double min = -std::numeric_limits<double>::infinity();
  double max = std::numeric_limits<double>::infinity();
  bool min_open = false;     // the value must be above min, not at it
  bool with_resume = false;  // the flag may go with --resume (a machine's setting, not the run's)
  // The flag's value times this is the field's (--turn-rate-deg sets radians).
  double flag_scale = 1.0;
  // A bool flag that sets the field to false (--hide-radar-distance).
  bool flag_negates = false;
};

// An enum field, read and written as one of its names.
template <typename Enum>
struct Choice {
  Enum& value;
  std::vector<std::pair<std::string, Enum>> names;
};

template <typename T>
struct IsChoice : std::false_type {};
template <typename Enum>
struct IsChoice<Choice<Enum>> : std::true_type {};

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
  if (value.is_number_integer()) {
    const int64_t v = value.get<int64_t>();
    if (v >= 0) return AssignWholeNumber(nlohmann::json(static_cast<uint64_t>(v)), field);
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
  return AssignWholeNumber(v >= 0 ? nlohmann::json(static_cast<uint64_t>(v)) : nlohmann::json(static_cast<int64_t>(v)),
                           field);
}

}  // namespace internal

// The field as JSON.
template <typename Field>
nlohmann::json OptionToJson(const Field& field) {
  if constexpr (IsChoice<Field>::value) {
    for (const auto& [name, value] : field.names) {
      if (value == field.value) return name;
    }
    return nullptr;
  } else {
    return field;
  }
}

// Sets `field` from `value`: a bool takes true or false; an integer a number
// with no fraction that fits it (256.0 is 256, 256.7 is refused); a float any
// number; a string a string; a Choice one of its names. InvalidArgument
// naming `what` ("train option updates", "--updates") otherwise.
template <typename Field>
absl::Status AssignOption(const nlohmann::json& value, const std::string& what, Field&& field) {
  using F = std::decay_t<Field>;
  if constexpr (IsChoice<F>::value) {
    if (value.is_string()) {
      for (const auto& [name, v] : field.names) {
        if (value.get<std::string>() == name) {
          field.value = v;
          return absl::OkStatus();
        }
      }
    }
    std::string names;
    for (const auto& choice : field.names) names += (names.empty() ? "" : ", ") + choice.first;
    return absl::InvalidArgumentError(fmt::format("{} must be one of {}, got {}", what, names, value.dump()));
  } else if constexpr (std::is_same_v<F, bool>) {
    if (!value.is_boolean()) return absl::InvalidArgumentError(fmt::format("{} must be true or false", what));
    field = value.get<bool>();
  } else if constexpr (std::is_same_v<F, std::string>) {
    if (!value.is_string()) return absl::InvalidArgumentError(fmt::format("{} must be a string", what));
    field = value.get<std::string>();
  } else if constexpr (std::is_integral_v<F>) {
    if (!internal::AssignWholeNumber(value, &field)) {
      const std::string range =
          sizeof(F) < 8 || std::is_unsigned_v<F>
              ? fmt::format(" in [{}, {}]", std::numeric_limits<F>::min(), std::numeric_limits<F>::max())
              : "";
      return absl::InvalidArgumentError(fmt::format("{} must be a whole number{}, got {}", what, range, value.dump()));
    }
  } else {
    if (!value.is_number()) return absl::InvalidArgumentError(fmt::format("{} must be a number", what));
    field = value.get<F>();
  }
  return absl::OkStatus();
}

// The info's range in words (">= 1 and <= 1e+06", "> 0"), "" when it has none.
inline std::string RangeText(const OptionInfo& info) {
  const std::string low = std::isinf(info.min) ? "" : fmt::format("{} {:g}", info.min_open ? ">" : ">=", info.min);
  const std::string high = std::isinf(info.max) ? "" : fmt::format("<= {:g}", info.max);
  return low + (!low.empty() && !high.empty() ? " and " : "") + high;
}

// Sets the field whose key is `key` among those for_each(f) visits.
// NotFound if there is none; InvalidArgument naming "`what` option KEY".
template <typename ForEach>
absl::Status AssignJsonOption(ForEach&& for_each, const std::string& key, const nlohmann::json& value,
                              std::string_view what) {
  bool known = false;
  absl::Status status;
  for_each([&](const OptionInfo& info, auto&& field) {
    if (known || key != info.key) return;
    known = true;
    const std::string name = fmt::format("{} option {}", what, key);
    status = AssignOption(value, name, field);
    using F = std::decay_t<decltype(field)>;
    if constexpr (std::is_integral_v<F> && !std::is_same_v<F, bool>) {
      // A whole number that does not fit is out of the option's range, not a fraction.
      const std::string range = RangeText(info);
      if (!status.ok() && !range.empty() && value.is_number() && std::isfinite(value.get<double>()) &&
          value.get<double>() == std::floor(value.get<double>())) {
        status = absl::InvalidArgumentError(fmt::format("{} must be {}, got {}", name, range, value.dump()));
      }
    }
  });
  if (!known) return absl::NotFoundError(fmt::format("unknown {} option '{}'", what, key));
  return status;
}

// OK if a number field lies in its info's range; InvalidArgument naming
// "`what` option KEY" otherwise. Other fields are always in range.
template <typename Field>
absl::Status CheckOptionRange(const OptionInfo& info, const Field& field, std::string_view what) {
  using F = std::decay_t<Field>;
  if constexpr (std::is_arithmetic_v<F> && !std::is_same_v<F, bool>) {
    const double v = static_cast<double>(field);
    const bool above = info.min_open ? v > info.min : v >= info.min;
    if (!std::isfinite(v) || !above || v > info.max) {
      return absl::InvalidArgumentError(
          fmt::format("{} option {} must be {}, got {}", what, info.key, RangeText(info), v));
    }
  }
  return absl::OkStatus();
}

}  // namespace desac::common
