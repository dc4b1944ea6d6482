#include "rpc/http_server.h"

#include <httplib.h>
#include <sys/socket.h>

#include <atomic>
#include <exception>
#include <thread>

#include "fmt/format.h"

namespace desac::rpc {

struct HttpServer::Impl {
  httplib::Server http;
  std::thread serving;
  std::atomic<bool> ended{false};  // the serving loop returned
  int port = 0;
};

absl::StatusOr<std::unique_ptr<HttpServer>> HttpServer::Start(const std::string& what, const std::string& listen,
                                                              const std::function<void(httplib::Server&)>& routes) {
  const size_t colon = listen.rfind(':');
  int port = -1;
  if (colon != std::string::npos && colon > 0) {
    try {
      size_t used = 0;
      port = std::stoi(listen.substr(colon + 1), &used);
      if (used != listen.size() - colon - 1 || port > 65535) port = -1;
    } catch (const std::exception&) {
      port = -1;
    }
  }
  if (port < 0)
    return absl::InvalidArgumentError(fmt::format("{}: listen address '{}' is not host:port", what, listen));
  std::string host = listen.substr(0, colon);
  if (host.size() > 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
  auto impl = std::make_unique<Impl>();
  Impl* self = impl.get();
  impl->http.new_task_queue = [] { return new httplib::ThreadPool(2); };
  // httplib's default adds SO_REUSEPORT, which lets a second endpoint share a busy port silently.
  impl->http.set_socket_options([](int socket) {
    const int yes = 1;
    setsockopt(socket, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });
  routes(impl->http);
  impl->port = port == 0 ? impl->http.bind_to_any_port(host) : (impl->http.bind_to_port(host, port) ? port : -1);
  if (impl->port <= 0) return absl::UnavailableError(fmt::format("{}: cannot listen on {}", what, listen));
  impl->serving = std::thread([self] {
    self->http.listen_after_bind();
    self->ended = true;
  });
  // httplib's stop() does nothing before the loop runs: wait for it, so that the destructor's stop() ends it.
  while (!impl->http.is_running() && !impl->ended) std::this_thread::yield();
  return std::unique_ptr<HttpServer>(new HttpServer(std::move(impl)));
}

HttpServer::HttpServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

HttpServer::~HttpServer() {
  impl_->http.stop();
  impl_->serving.join();
}

int HttpServer::port() const { return impl_->port; }

}  // namespace desac::rpc
