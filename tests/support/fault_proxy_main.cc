// desac-fault-proxy: the tests' fault proxy as a command, for measurements
// and manual fault runs (scripts/bench-delay.py).
//
//   desac-fault-proxy --target HOST:PORT [--delay-ms D] [--bandwidth BYTES_PER_S]
//
// Prints "listening on 127.0.0.1:PORT" and forwards until SIGINT or SIGTERM.
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <string>

#include "tests/support/fault_proxy.h"

int main(int argc, char** argv) {
  std::string target;
  long delay_ms = 0, bandwidth = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--target") {
      target = argv[i + 1];
    } else if (flag == "--delay-ms") {
      delay_ms = std::strtol(argv[i + 1], nullptr, 10);
    } else if (flag == "--bandwidth") {
      bandwidth = std::strtol(argv[i + 1], nullptr, 10);
    } else {
      std::cerr << "desac-fault-proxy: error: unknown flag " << flag << "\n";
      return 2;
    }
  }
  if (target.empty() || (argc - 1) % 2 != 0) {
    std::cerr << "usage: desac-fault-proxy --target HOST:PORT [--delay-ms D] [--bandwidth BYTES_PER_S]\n";
    return 2;
  }
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);  // before the proxy's threads, which inherit it
  desac::testing::FaultProxy proxy(target);
  proxy.SetDelay(std::chrono::milliseconds(delay_ms));
  proxy.SetBandwidth(bandwidth);
  std::cout << "listening on " << proxy.address() << std::endl;
  int signal = 0;
  sigwait(&stop, &signal);
  std::cout << "stopped; " << proxy.connections_accepted() << " connections, " << proxy.bytes_forwarded()
            << " bytes forwarded" << std::endl;
  return 0;
}
