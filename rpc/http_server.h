// A plain-HTTP endpoint on cpp-httplib for the process's own pages: the
// Prometheus scrape (rpc/metrics.h) and the dashboard (rpc/dashboard.h).
// prometheus-cpp's own server (civetweb) cannot start a thread in this binary:
// its small fixed thread stacks are below glibc's minimum once LibTorch's and
// OpenBLAS's thread-local storage is counted; httplib's threads have the
// default stack.
#pragma once

#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace httplib {
class Server;
}

namespace desac::rpc {

class HttpServer {
 public:
  // Binds `listen` (host:port; port 0 picks a free one), lets `routes` add
  // the handlers, and serves on two threads. InvalidArgument for an address
  // that is not host:port, Unavailable if it cannot be bound; both name
  // `what` and the address.
  static absl::StatusOr<std::unique_ptr<HttpServer>> Start(const std::string& what, const std::string& listen,
                                                           const std::function<void(httplib::Server&)>& routes);
  ~HttpServer();  // no handler runs once it returns
  HttpServer(const HttpServer&) = delete;
  HttpServer& operator=(const HttpServer&) = delete;

  int port() const;

 private:
  struct Impl;
  explicit HttpServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace desac::rpc
