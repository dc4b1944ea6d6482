// A Prometheus endpoint as a scraper sees it: GET /metrics over HTTP, the
// text format parsed into series ("name{label="value",...}", labels in the
// sorted order the format prints them) and their values.
#pragma once

#include <httplib.h>

#include <map>
#include <sstream>
#include <string>

#include "fmt/format.h"
#include "gtest/gtest.h"

namespace desac::testing {

using Series = std::map<std::string, double>;

// Every sample line of a scrape; comments and blank lines skipped.
inline Series ParseMetrics(const std::string& text) {
  Series series;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    if (line.empty() || line[0] == '#') continue;
    const size_t space = line.rfind(' ');
    EXPECT_NE(space, std::string::npos) << line;
    if (space == std::string::npos) continue;
    series[line.substr(0, space)] = std::stod(line.substr(space + 1));
  }
  return series;
}

inline Series Scrape(int port) {
  httplib::Client client("127.0.0.1", port);
  client.set_connection_timeout(5);
  client.set_read_timeout(10);
  const httplib::Result r = client.Get("/metrics");
  EXPECT_TRUE(r && r->status == 200) << "GET 127.0.0.1:" << port << "/metrics";
  if (!r || r->status != 200) return {};
  EXPECT_EQ(r->get_header_value("Content-Type").rfind("text/plain; version=0.0.4", 0), 0u);
  return ParseMetrics(r->body);
}

// The value of a series, or -1 (counted as a failure) when the scrape lacks it.
inline double Value(const Series& s, const std::string& name, const std::map<std::string, std::string>& labels = {}) {
  std::string key = name;
  if (!labels.empty()) {
    key += "{";
    for (const auto& [label, value] : labels) key += fmt::format("{}=\"{}\",", label, value);
    key.back() = '}';
  }
  const auto it = s.find(key);
  EXPECT_NE(it, s.end()) << key << " not in the scrape";
  return it == s.end() ? -1 : it->second;
}

}  // namespace desac::testing
