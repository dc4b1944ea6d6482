// desac._core: the radar environment's batched kernel, trained agents, the
// C++ actor over a Python environment and the status clients, for the Python package in python/desac (which adds the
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
#include <vector>

#include "common/error_text.h"
#include "env/batch_env.h"
#include "env/radar_env.h"
#include "env/vec_env.h"
#include "fmt/format.h"
#include "model/agent.h"
#include "nlohmann/json.hpp"
#include "rpc/clients.h"
#include "rpc/remote_actor.h"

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
  void SetParameters(const EnvParameters& parameters) {
    if (auto s = env_.SetParameters(parameters); !s.ok()) Raise(s);
  }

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

// Any registry environment by name (env::MakeBatchEnv), for desac.VecEnv. A
// reseed makes new environments: views taken before it are of the old ones,
// which the views keep alive.
class BatchEnvCore {
 public:
  BatchEnvCore(const std::string& name, int64_t num_envs, uint64_t seed) : num_envs_(num_envs) {
    options_.name = name;
    Reseed(seed);
  }

  void Reseed(uint64_t seed) {
    env_ = std::shared_ptr<env::BatchEnv>(ValueOr(env::MakeBatchEnv(options_, num_envs_, seed)));
    ended_ = false;
  }
  void SetParameters(const EnvParameters& parameters) {
    if (auto s = env_->SetParameters(parameters); !s.ok()) Raise(s);
  }
  void Step(const FloatArray& actions) {
    const int a = spec().action_size;
    if (actions.size() != num_envs_ * a) {
      throw py::value_error(fmt::format("actions must hold ({}, {}) values, got {}", num_envs_, a, actions.size()));
    }
    const float* x = actions.data();
    for (py::ssize_t i = 0; i < actions.size(); ++i) {
      if (std::isnan(x[i])) throw py::value_error(fmt::format("actions[{}] is NaN", i / a));
    }
    {
      py::gil_scoped_release release;
      env_->Step(x);
    }
    const env::Outcome* o = env_->outcomes();
    ended_ = std::any_of(o, o + num_envs_, [](env::Outcome x) { return x != env::Outcome::kRunning; });
  }

  const EnvSpec& spec() const { return env_->spec(); }
  int64_t size() const { return num_envs_; }
  bool episodes_ended() const { return ended_; }
  double max_abs_observation() const { return ValueOr(env::OutputBoundsOf(options_)).max_abs_observation; }
  // A read-only view of one of the environment's buffers, keeping it alive.
  template <typename T>
  py::array View(const T* data, bool rows) const {
    std::vector<py::ssize_t> shape{num_envs_};
    if (rows) shape.push_back(spec().observation_size);
    auto keep = new std::shared_ptr<env::BatchEnv>(env_);
    return ::desac::python::View(data, std::move(shape), py::capsule(keep, [](void* p) {
                                   delete static_cast<std::shared_ptr<env::BatchEnv>*>(p);
                                 }));
  }
  const env::BatchEnv& env() const { return *env_; }

 private:
  env::EnvOptions options_;
  const int64_t num_envs_;
  std::shared_ptr<env::BatchEnv> env_;
  bool ended_ = false;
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

// A Python object with Gymnasium's vector API as the C++ actor's BatchEnv:
// num_envs; reset(seed=) -> (observations, info); step(actions) ->
// (observations, rewards, terminated, truncated, info), an ended episode reset
// in the same step with its last observation in info["final_observation"]
// (Gymnasium 0.29) or info["final_obs"]. The actions reach Python as a view
// of the actor's buffer, and the observations stay in the array step returned
// (no copy when it is float32 and C-contiguous); rewards, flags and final
// rows are copied. Every call into Python holds the GIL; an exception ends
// the actor through status(), with its first line.
class PythonVecEnv final : public env::BatchEnv {
 public:
  // Resets `env` with `seed`; InvalidArgument if it does not fit `spec` and K.
  // `env` is borrowed: its reference is taken under the GIL.
  static absl::StatusOr<std::unique_ptr<PythonVecEnv>> Create(py::handle env, const EnvSpec& spec, int64_t k,
                                                              uint64_t seed) {
    py::gil_scoped_acquire gil;
    std::unique_ptr<PythonVecEnv> e(new PythonVecEnv(py::reinterpret_borrow<py::object>(env), spec, k));
    if (auto s = e->Reset(seed); !s.ok()) return absl::InvalidArgumentError(s.message());
    return e;
  }

  // env.reset(seed=seed); what it raised is also status() from here on.
  absl::Status Reset(uint64_t seed) override {
    py::gil_scoped_acquire gil;
    try {
      const py::tuple first = env_.attr("reset")(py::arg("seed") = seed);
      if (auto s = TakeObservations(first[0]); !s.ok()) return status_ = s;
    } catch (const std::exception& ex) {
      return status_ =
                 absl::InternalError(fmt::format("the environment's reset raised {}", common::FirstLine(ex.what())));
    }
    std::fill(returns_.begin(), returns_.end(), 0.0);
    std::fill(lengths_.begin(), lengths_.end(), 0);
    return absl::OkStatus();
  }

  ~PythonVecEnv() override {
    py::gil_scoped_acquire gil;
    env_ = py::object();
    observations_ = py::object();
  }

  void Step(const float* actions) override {
    py::gil_scoped_acquire gil;
    try {
      const py::ssize_t a = spec_.action_size;
      // A view of the actor's actions, owned by nothing (valid during the call).
      const py::array view(py::dtype::of<float>(), {static_cast<py::ssize_t>(k_), a}, {}, actions,
                           py::capsule(actions, [](void*) {}));
      const py::tuple out = env_.attr("step")(view);
      if (out.size() != 5) throw py::value_error("step must return (obs, reward, terminated, truncated, info)");
      if (auto s = TakeObservations(out[0]); !s.ok()) {
        status_ = s;
        return;
      }
      const auto reward = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(out[1]);
      const auto terminated = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(out[2]);
      const auto truncated = py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(out[3]);
      for (const py::array* x : {static_cast<const py::array*>(&reward), static_cast<const py::array*>(&terminated),
                                 static_cast<const py::array*>(&truncated)}) {
        if (!*x || x->size() != k_)
          throw py::value_error(fmt::format("step's rewards and flags must hold {} values", k_));
      }
      const py::dict info = py::reinterpret_borrow<py::dict>(out[4]);
      py::object finals;
      for (const char* key : {"final_observation", "final_obs"}) {
        if (info.contains(key)) finals = info[key];
      }
      const int d = spec_.observation_size;
      for (int64_t i = 0; i < k_; ++i) {
        rewards_[i] = reward.data()[i];
        returns_[i] += rewards_[i];
        ++lengths_[i];
        terminated_[i] = terminated.data()[i];
        const bool ended = terminated.data()[i] || truncated.data()[i];
        outcomes_[i] = !ended ? env::Outcome::kRunning
                              : (terminated.data()[i] ? env::Outcome::kTerminated : env::Outcome::kTimeout);
        if (!ended) continue;
        if (!finals) {
          throw py::value_error(
              "an episode ended and info has no final_observation (the actor needs same-step autoreset)");
        }
        const auto row = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(finals[py::int_(i)]);
        if (!row || row.size() != d)
          throw py::value_error(fmt::format("final_observation[{}] must hold {} values", i, d));
        std::copy_n(row.data(), d, &final_observations_[i * d]);
        final_returns_[i] = returns_[i];
        final_lengths_[i] = lengths_[i];
        returns_[i] = 0;
        lengths_[i] = 0;
      }
    } catch (const std::exception& ex) {
      status_ = absl::InternalError(fmt::format("the environment's step raised {}", common::FirstLine(ex.what())));
    }
  }

  // Parameters go to the environment's set_parameters(dict); one without it takes none.
  absl::Status CheckParameters(const EnvParameters& parameters) const override {
    if (parameters.empty()) return absl::OkStatus();
    py::gil_scoped_acquire gil;
    if (py::hasattr(env_, "set_parameters")) return absl::OkStatus();
    return absl::InvalidArgumentError(
        fmt::format("the environment has no set_parameters for {}", EnvParametersText(parameters)));
  }
  absl::Status SetParameters(const EnvParameters& parameters) override {
    if (auto s = CheckParameters(parameters); !s.ok() || parameters.empty()) return s;
    py::gil_scoped_acquire gil;
    try {
      env_.attr("set_parameters")(py::cast(parameters));
    } catch (const std::exception& ex) {
      return absl::InvalidArgumentError(fmt::format("set_parameters raised {}", common::FirstLine(ex.what())));
    }
    return absl::OkStatus();
  }
  absl::Status status() const override { return status_; }

  const EnvSpec& spec() const override { return spec_; }
  int64_t size() const override { return k_; }
  const float* observations() const override { return observations_data_; }
  const float* rewards() const override { return rewards_.data(); }
  const env::Outcome* outcomes() const override { return outcomes_.data(); }
  const uint8_t* terminated() const override { return terminated_.data(); }
  const float* final_observations() const override { return final_observations_.data(); }
  const double* final_returns() const override { return final_returns_.data(); }
  const int32_t* final_lengths() const override { return final_lengths_.data(); }

 private:
  PythonVecEnv(py::object env, const EnvSpec& spec, int64_t k)
      : env_(std::move(env)),
        spec_(spec),
        k_(k),
        rewards_(k),
        outcomes_(k, env::Outcome::kRunning),
        terminated_(k),
        final_observations_(k * spec.observation_size),
        final_returns_(k),
        returns_(k),
        final_lengths_(k),
        lengths_(k) {}

  // Keeps `obs` (converted to float32 rows only if it is not already).
  absl::Status TakeObservations(const py::handle& obs) {
    auto rows = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(obs);
    if (!rows || rows.ndim() != 2 || rows.shape(0) != k_ || rows.shape(1) != spec_.observation_size) {
      return absl::InvalidArgumentError(fmt::format("the environment's observations must have shape ({}, {}), got {}",
                                                    k_, spec_.observation_size,
                                                    std::string(py::str(py::getattr(obs, "shape", py::none())))));
    }
    observations_data_ = rows.data();
    observations_ = std::move(rows);
    return absl::OkStatus();
  }

  py::object env_, observations_;
  const float* observations_data_ = nullptr;
  const EnvSpec spec_;
  const int64_t k_;
  std::vector<float> rewards_;
  std::vector<env::Outcome> outcomes_;
  std::vector<uint8_t> terminated_;
  std::vector<float> final_observations_;
  std::vector<double> final_returns_, returns_;
  std::vector<int32_t> final_lengths_, lengths_;
  absl::Status status_;
};

// `desac actor` over a Python environment: the C++ actor (acknowledged
// inserts and resends, the weights stream, episode reports, token and TLS)
// with PythonVecEnv as its environments. Run() releases the GIL; the factory
// holds the Python environment, released where pybind destroys this (with the GIL).
class RemoteActorCore {
 public:
  RemoteActorCore(py::object env, rpc::RemoteActorOptions options, const EnvSpec& spec) : options_(std::move(options)) {
    options_.external_envs = rpc::RemoteActorOptions::ExternalEnvs{
        spec,
        [env = std::make_shared<py::object>(std::move(env)), spec, k = options_.core.envs,
         seed = options_.core.seed]() -> absl::StatusOr<std::unique_ptr<env::BatchEnv>> {
          absl::StatusOr<std::unique_ptr<PythonVecEnv>> e = PythonVecEnv::Create(*env, spec, k, seed);
          if (!e.ok()) return e.status();
          return std::unique_ptr<env::BatchEnv>(std::move(*e));
        }};
    if (auto s = options_.Validate(); !s.ok()) Raise(s);
    actor_ = std::make_unique<rpc::RemoteActor>(options_);
  }
  void Run() {
    absl::Status s;
    {
      py::gil_scoped_release release;
      s = actor_->Run();
    }
    if (!s.ok()) Raise(s);
  }
  void Stop() { actor_->Stop(); }
  const rpc::RemoteActorCounters& counters() const { return actor_->counters(); }

 private:
  rpc::RemoteActorOptions options_;
  std::unique_ptr<rpc::RemoteActor> actor_;
};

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
  rpc::PollReconnectsPromptly();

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
      .def("set_parameters", &RadarVecEnvCore::SetParameters, py::arg("parameters"))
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

  py::class_<BatchEnvCore> batch(m, "BatchEnvCore");
  batch.def(py::init<const std::string&, int64_t, uint64_t>(), py::arg("env"), py::arg("num_envs"), py::arg("seed"))
      .def("reseed", &BatchEnvCore::Reseed, py::arg("seed"))
      .def("set_parameters", &BatchEnvCore::SetParameters, py::arg("parameters"))
      .def("step", &BatchEnvCore::Step, py::arg("actions"))
      .def_property_readonly("num_envs", &BatchEnvCore::size)
      .def_property_readonly("observation_size", [](const BatchEnvCore& e) { return e.spec().observation_size; })
      .def_property_readonly("action_size", [](const BatchEnvCore& e) { return e.spec().action_size; })
      .def_property_readonly("episodes_ended", &BatchEnvCore::episodes_ended)
      .def_property_readonly("max_abs_observation", &BatchEnvCore::max_abs_observation)
      .def_property_readonly("observations", [](const BatchEnvCore& e) { return e.View(e.env().observations(), true); })
      .def_property_readonly("final_observations",
                             [](const BatchEnvCore& e) { return e.View(e.env().final_observations(), true); })
      .def_property_readonly("rewards", [](const BatchEnvCore& e) { return e.View(e.env().rewards(), false); })
      .def_property_readonly("terminated", [](const BatchEnvCore& e) { return e.View(e.env().terminated(), false); })
      .def_property_readonly(
          "outcomes",
          [](const BatchEnvCore& e) { return e.View(reinterpret_cast<const uint8_t*>(e.env().outcomes()), false); })
      .def_property_readonly("final_returns",
                             [](const BatchEnvCore& e) { return e.View(e.env().final_returns(), false); })
      .def_property_readonly("final_lengths",
                             [](const BatchEnvCore& e) { return e.View(e.env().final_lengths(), false); });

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

  py::class_<RemoteActorCore>(m, "RemoteActorCore")
      .def(py::init([](py::object env, int observation_size, int action_size, int num_envs, const std::string& replay,
                       const std::string& learner, int id, uint64_t seed, int chunk, int log_every_ms,
                       const std::string& token_file, const std::string& ca, const std::string& cert,
                       const std::string& key) {
             rpc::RemoteActorOptions o;
             o.replay = replay;
             o.learner = learner;
             o.core.id = id;
             o.core.seed = seed;
             o.core.envs = num_envs;
             o.chunk = chunk;
             o.log_every_ms = log_every_ms;
             o.security = Security(token_file, ca, cert, key);
             return std::make_unique<RemoteActorCore>(std::move(env), o,
                                                      EnvSpec{"python", observation_size, action_size});
           }),
           py::arg("env"), py::arg("observation_size"), py::arg("action_size"), py::arg("num_envs"), py::arg("replay"),
           py::arg("learner"), py::arg("id"), py::arg("seed"), py::arg("chunk"), py::arg("log_every_ms"),
           py::arg("token_file"), py::arg("ca"), py::arg("cert"), py::arg("key"))
      .def("run", &RemoteActorCore::Run)
      .def("stop", &RemoteActorCore::Stop)
      .def_property_readonly("counters", [](const RemoteActorCore& a) {
        py::dict d;
        rpc::ForEachActorCounter(a.counters(), [&](const char* name, const auto& c) { d[name] = c.load(); });
        return d;
      });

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
