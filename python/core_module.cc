// desac._core: the radar environment's batched kernel, trained agents and the
// status clients, for the Python package in python/desac (which adds the
// spaces and the info dict). Arrays the environment returns are read-only
// views of its own buffers: valid, and overwritten, until the next step.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <chrono>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "env/radar_env.h"
#include "env/vec_env.h"
#include "fmt/format.h"
#include "model/agent.h"
#include "nlohmann/json.hpp"
#include "rpc/clients.h"

namespace py = pybind11;

namespace desac::python {
namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;

// Python's own exception for each status a caller can act on.
[[noreturn]] void Raise(const absl::Status& s) {
  const std::string message(s.message());
  switch (s.code()) {
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange:
      throw py::value_error(message);
    case absl::StatusCode::kNotFound:
      PyErr_SetString(PyExc_FileNotFoundError, message.c_str());
      throw py::error_already_set();
    case absl::StatusCode::kUnavailable:
    case absl::StatusCode::kDeadlineExceeded:
      PyErr_SetString(PyExc_ConnectionError, message.c_str());
      throw py::error_already_set();
    case absl::StatusCode::kUnauthenticated:
    case absl::StatusCode::kPermissionDenied:
      PyErr_SetString(PyExc_PermissionError, message.c_str());
      throw py::error_already_set();
    default:
      throw std::runtime_error(message);
  }
}

template <typename T>
T ValueOr(absl::StatusOr<T> s) {
  if (!s.ok()) Raise(s.status());
  return std::move(*s);
}

// A read-only array over `data`, kept alive by `owner`.
template <typename T>
py::array View(const T* data, std::vector<py::ssize_t> shape, py::handle owner) {
  py::array a(py::dtype::of<T>(), std::move(shape), {}, data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

// Rows of `width` floats: [n, width], or one row [width]; returns n.
py::ssize_t Rows(const FloatArray& a, py::ssize_t width, const char* what) {
  if (a.ndim() == 2 && a.shape(1) == width) return a.shape(0);
  if (a.ndim() == 1 && a.shape(0) == width) return 1;
  throw py::value_error(fmt::format(
      "{} must have shape (n, {}), got {}", what, width,
      std::string(py::str(py::tuple(py::cast(std::vector<py::ssize_t>(a.shape(), a.shape() + a.ndim())))))));
}

class RadarVecEnvCore {
 public:
  RadarVecEnvCore(int64_t num_envs, uint64_t seed, const env::RadarEnvOptions& options)
      : options_(options), env_(ValueOr(env::VecEnv::Create(options, num_envs, seed))) {}

  // A new run seed: every environment restarts in the same buffers (copy
  // assignment keeps the vectors' storage), so earlier views stay valid memory.
  void Reseed(uint64_t seed) {
    const float* before = env_.observations();
    const env::VecEnv fresh = ValueOr(env::VecEnv::Create(options_, env_.size(), seed));
    env_ = fresh;
    if (env_.observations() != before) throw std::logic_error("desac: the environment's buffers moved");
  }
  void Reset() { env_.Reset(); }

  void Step(const FloatArray& actions) {
    const py::ssize_t n = env_.size();
    if (actions.size() != n || (actions.ndim() == 2 && actions.shape(1) != 1) || actions.ndim() > 2) {
      throw py::value_error(fmt::format("actions must have shape ({},) or ({}, 1), got {} values in {} dimensions", n,
                                        n, actions.size(), actions.ndim()));
    }
    const float* a = actions.data();
    for (py::ssize_t i = 0; i < n; ++i) {
      if (std::isnan(a[i])) throw py::value_error(fmt::format("actions[{}] is NaN", i));
    }
    py::gil_scoped_release release;
    env_.Step(a);
  }

  int64_t size() const { return env_.size(); }
  const env::VecEnv& env() const { return env_; }
  const env::RadarEnvOptions& options() const { return options_; }

 private:
  const env::RadarEnvOptions options_;
  env::VecEnv env_;
};

class AgentCore {
 public:
  AgentCore(const std::string& path, uint64_t seed) : agent_(ValueOr(model::Agent::Load(path, seed))) {}

  py::array_t<float> Act(const FloatArray& obs, bool deterministic) {
    const model::NetworkOptions& o = agent_->options();
    const py::ssize_t n = Rows(obs, o.observation_size, "observations");
    py::array_t<float> actions({n, static_cast<py::ssize_t>(o.action_size)});
    float* out = actions.mutable_data();
    {
      py::gil_scoped_release release;
      agent_->Act(obs.data(), n, deterministic, out);
    }
    return actions;
  }

  std::pair<py::array_t<float>, py::array_t<float>> Uncertainty(const FloatArray& obs, const FloatArray& actions) {
    const model::NetworkOptions& o = agent_->options();
    const py::ssize_t n = Rows(obs, o.observation_size, "observations");
    if (actions.size() != n * o.action_size) {
      throw py::value_error(fmt::format("actions must hold {} values (one row per observation), got {}",
                                        n * o.action_size, actions.size()));
    }
    py::array_t<float> ue(n), ua(n);
    absl::Status s;
    {
      py::gil_scoped_release release;
      s = agent_->Uncertainty(obs.data(), actions.data(), n, ue.mutable_data(), ua.mutable_data());
    }
    if (!s.ok()) Raise(s);
    return {ue, ua};
  }

  model::Agent& agent() { return *agent_; }

 private:
  std::unique_ptr<model::Agent> agent_;
};

rpc::ClientSecurity Security(const std::string& token_file, const std::string& ca, const std::string& cert,
                             const std::string& key) {
  return rpc::ClientSecurity{ValueOr(rpc::LoadToken(token_file)), ValueOr(rpc::LoadTls({cert, key, ca, false}))};
}

std::chrono::milliseconds Milliseconds(double seconds) {
  if (!(seconds > 0)) throw py::value_error(fmt::format("timeout must be > 0 seconds, got {}", seconds));
  return std::chrono::milliseconds(static_cast<int64_t>(std::ceil(seconds * 1000)));
}

// One call of a status client, the GIL released while it waits; the answer as JSON text.
template <typename Client, typename Answer, typename ToJson>
std::string AskJson(const std::string& address, double timeout, const rpc::ClientSecurity& security,
                    absl::StatusOr<Answer> (Client::*call)(std::chrono::milliseconds) const, ToJson to_json) {
  const Client client(address, security);
  const std::chrono::milliseconds deadline = Milliseconds(timeout);
  absl::StatusOr<Answer> answer;
  {
    py::gil_scoped_release release;
    answer = (client.*call)(deadline);
  }
  return to_json(ValueOr(std::move(answer))).dump();
}

}  // namespace
}  // namespace desac::python

PYBIND11_MODULE(_core, m) {
  using namespace desac;
  using namespace desac::python;
  m.doc() = "DESAC's C++ core: the radar environment, trained agents, status clients";

  py::class_<RadarVecEnvCore> env_class(m, "RadarVecEnvCore");
  env_class
      .def(py::init([](int64_t num_envs, uint64_t seed, float detection_scale, float start_x, float start_y,
                       std::optional<float> start_heading, int32_t time_limit) {
             env::RadarEnvOptions o;
             o.detection_scale = detection_scale;
             o.start_x = start_x;
             o.start_y = start_y;
             o.start_heading = start_heading;
             o.time_limit = time_limit;
             return std::make_unique<RadarVecEnvCore>(num_envs, seed, o);
           }),
           py::arg("num_envs"), py::arg("seed"), py::arg("detection_scale"), py::arg("start_x"), py::arg("start_y"),
           py::arg("start_heading"), py::arg("time_limit"))
      .def("reseed", &RadarVecEnvCore::Reseed, py::arg("seed"))
      .def("reset", &RadarVecEnvCore::Reset)
      .def("step", &RadarVecEnvCore::Step, py::arg("actions"))
      .def_property_readonly("num_envs", &RadarVecEnvCore::size)
      .def_property_readonly("episodes_ended", [](const RadarVecEnvCore& e) { return e.env().episodes_ended(); })
      .def_property_readonly("max_abs_observation", [](const RadarVecEnvCore& e) {
        return env::OutputBoundsOf(e.options()).max_abs_observation;
      });
  // Read-only views of the environment's output buffers: one value, or one observation row, per environment.
  const auto view = [&](const char* name, auto buffer, bool rows) {
    env_class.def_property_readonly(name, [buffer, rows](py::object self) {
      const auto& e = self.cast<const RadarVecEnvCore&>();
      std::vector<py::ssize_t> shape{e.size()};
      if (rows) shape.push_back(env::kRadarObservationSize);
      return View(buffer(e.env()), std::move(shape), self);
    });
  };
  view(
      "observations", [](const env::VecEnv& e) { return e.observations(); }, true);
  view(
      "final_observations", [](const env::VecEnv& e) { return e.final_observations(); }, true);
  view(
      "rewards", [](const env::VecEnv& e) { return e.rewards(); }, false);
  view(
      "terminated", [](const env::VecEnv& e) { return e.terminated(); }, false);
  view(
      "truncated", [](const env::VecEnv& e) { return e.truncated(); }, false);
  view(
      "outcomes", [](const env::VecEnv& e) { return reinterpret_cast<const uint8_t*>(e.outcomes()); }, false);
  view(
      "final_returns", [](const env::VecEnv& e) { return e.final_returns(); }, false);
  view(
      "final_lengths", [](const env::VecEnv& e) { return e.final_lengths(); }, false);

  py::class_<AgentCore>(m, "AgentCore")
      .def(py::init<const std::string&, uint64_t>(), py::arg("path"), py::arg("seed"))
      .def("act", &AgentCore::Act, py::arg("observations"), py::arg("deterministic"))
      .def("uncertainty", &AgentCore::Uncertainty, py::arg("observations"), py::arg("actions"))
      .def(
          "reseed", [](AgentCore& a, uint64_t seed) { a.agent().Reseed(seed); }, py::arg("seed"))
      .def_property_readonly("algo",
                             [](AgentCore& a) { return std::string(model::AlgoName(a.agent().options().algo)); })
      .def_property_readonly("critics", [](AgentCore& a) { return a.agent().options().critics; })
      .def_property_readonly("has_uncertainty", [](AgentCore& a) { return a.agent().has_uncertainty(); });

  m.def(
      "learner_status_json",
      [](const std::string& address, double timeout, const std::string& token_file, const std::string& ca,
         const std::string& cert, const std::string& key) {
        return AskJson(address, timeout, Security(token_file, ca, cert, key), &rpc::LearnerClient::GetStatus,
                       [](const job::TrainStatus& s) { return nlohmann::json(s); });
      },
      py::arg("address"), py::arg("timeout"), py::arg("token_file"), py::arg("ca"), py::arg("cert"), py::arg("key"));
  m.def(
      "replay_info_json",
      [](const std::string& address, double timeout, const std::string& token_file, const std::string& ca,
         const std::string& cert, const std::string& key) {
        return AskJson(address, timeout, Security(token_file, ca, cert, key), &rpc::ReplayClient::Info,
                       [](const replay::ReplayInfo& info) {
                         nlohmann::json j = nlohmann::json::object();
                         replay::ForEachReplayInfoField(info, [&](const char* name, const auto& v) { j[name] = v; });
                         return j;
                       });
      },
      py::arg("address"), py::arg("timeout"), py::arg("token_file"), py::arg("ca"), py::arg("cert"), py::arg("key"));
}
