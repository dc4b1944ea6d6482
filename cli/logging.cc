#include "cli/logging.h"

#include <grpc/support/log.h>

#include <cstring>
#include <memory>
#include <vector>

#include "nlohmann/json.hpp"
#include "spdlog/pattern_formatter.h"
#include "spdlog/spdlog.h"

namespace desac::cli {
namespace {

// %j: the message as a JSON string, quotes and escapes included.
class JsonMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    const std::string quoted = nlohmann::json(std::string(msg.payload.data(), msg.payload.size())).dump();
    dest.append(quoted.data(), quoted.data() + quoted.size());
  }
  std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<JsonMessage>(); }
};

// gRPC's own lines, through spdlog at debug: a refusal the command reports in
// one line (a port in use) came with gRPC's multi-kilobyte error line on
// stderr beside it. A failed internal assertion, before gRPC aborts, stays an error.
void GrpcToSpdlog(gpr_log_func_args* args) {
  const bool assertion = std::strncmp(args->message, "assertion failed", 16) == 0;
  spdlog::log(assertion ? spdlog::level::err : spdlog::level::debug, "grpc {}:{}: {}", args->file, args->line,
              args->message);
}

}  // namespace

void AddLogFlags(CLI::App* app, LogFlags* f) {
  app->add_option("--log-level", f->level, "Least severe log lines shown")
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}))
      ->capture_default_str();
  app->add_option("--log-format", f->format, "text, or json: one object per line for a log collector")
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();
}

void ConfigureLogging(const LogFlags& f) {
  if (f.format == "json") {
    auto formatter = std::make_unique<spdlog::pattern_formatter>(spdlog::pattern_time_type::utc);
    formatter->add_flag<JsonMessage>('j').set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%eZ","level":"%l","message":%j})");
    spdlog::set_formatter(std::move(formatter));
  } else {
    spdlog::set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%l] %v");
  }
  spdlog::set_level(spdlog::level::from_str(f.level));
  gpr_set_log_function(GrpcToSpdlog);
  // Logs usually go to files that someone tails: every line at once.
  spdlog::flush_on(spdlog::level::trace);
}

}  // namespace desac::cli
