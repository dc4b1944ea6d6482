// The flags of an option table (common/option_table.h): one per entry that
// names one, registered on a command and applied to the options through the
// same conversion as a --config file, so a flag and its JSON key can never
// disagree or be forgotten one without the other.
#pragma once

#include <cmath>
#include <map>
#include <string>
#include <type_traits>

#include "CLI/CLI.hpp"
#include "absl/status/status.h"
#include "common/option_table.h"
#include "fmt/format.h"
#include "nlohmann/json.hpp"

namespace desac::cli {

// What was given on the command line, by flag.
using GivenFlags = std::map<std::string, std::string>;

// Registers the flags of the entries for_each(f) visits (f(info, field)) for
// which keep(info) holds; the values land in *given. Every one but those
// with_resume excludes --resume where the command has it.
template <typename ForEach, typename Keep>
void AddOptionFlags(CLI::App* app, ForEach&& for_each, Keep&& keep, GivenFlags* given) {
  for_each([&](const common::OptionInfo& info, auto&& field) {
    if (info.flag == nullptr || !keep(info)) return;
    using F = std::decay_t<decltype(field)>;
    CLI::Option* option;
    if constexpr (std::is_same_v<F, bool>) {
      const std::string value = info.flag_negates ? "false" : "true";
      option = app->add_flag_callback(
          info.flag, [given, flag = std::string(info.flag), value] { (*given)[flag] = value; }, info.help);
    } else {
      option = app->add_option_function<std::string>(
          info.flag, [given, flag = std::string(info.flag)](const std::string& v) { (*given)[flag] = v; }, info.help);
      if constexpr (common::IsChoice<F>::value) {
        std::string names;
        for (const auto& choice : field.names) names += (names.empty() ? "" : ",") + choice.first;
        option->type_name("{" + names + "}");
      } else if constexpr (std::is_arithmetic_v<F>) {
        std::string type = std::is_integral_v<F> ? "INT" : "FLOAT";
        if (info.flag_scale == 1.0 && (std::isfinite(info.min) || std::isfinite(info.max))) {
          type += fmt::format(" in {}{:g}, {:g}]", info.min_open ? "(" : "[", info.min, info.max);
        }
        option->type_name(type);
      }
    }
    if (!info.with_resume && app->get_option_no_throw("--resume") != nullptr) option->excludes("--resume");
  });
}

// Applies the flags in `given` to the entries for_each(f) visits.
// InvalidArgument naming the flag for a value its field cannot take.
template <typename ForEach>
absl::Status ApplyOptionFlags(ForEach&& for_each, const GivenFlags& given) {
  absl::Status status;
  for_each([&](const common::OptionInfo& info, auto&& field) {
    if (!status.ok() || info.flag == nullptr) return;
    const auto it = given.find(info.flag);
    if (it == given.end()) return;
    using F = std::decay_t<decltype(field)>;
    nlohmann::json value;
    if constexpr (std::is_same_v<F, bool>) {
      value = it->second == "true";
    } else if constexpr (std::is_same_v<F, std::string> || common::IsChoice<F>::value) {
      value = it->second;
    } else {
      value = nlohmann::json::parse(it->second, nullptr, /*allow_exceptions=*/false);
      if (!value.is_number()) {
        status = absl::InvalidArgumentError(fmt::format("{} must be a number, got '{}'", info.flag, it->second));
        return;
      }
      if (info.flag_scale != 1.0) value = value.get<double>() * info.flag_scale;
    }
    status = common::AssignOption(value, info.flag, field);
  });
  return status;
}

}  // namespace desac::cli
