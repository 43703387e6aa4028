// MuJoCo plugins over the emo C ABI (include/emo.h), registered when the library is loaded
// (mj_loadPluginLibrary):
//
//   emo.uncertainty  sensor: u(s, a), the penalised reward r - lambda u, and the predicted next
//                    observation, for the current observation s and actuator forces a;
//   emo.policy       actuator: every actuator of the instance gets its force from the file's
//                    policy, tanh(mu(s)) in the action bounds, in one forward pass.
//
// Configuration (MJCF <config key=... value=.../>): `model` (path of the .emo file), `layout`
// (halfcheetah | hopper | walker2d: the Gymnasium v4 observations; or generic), and for generic
// `qpos` / `qvel` (space-separated indices) and optional `qvel_clip`. See docs/ffi.md.
//
// Built against the headers of the MuJoCo the project uses and linked with the emo-ffi static
// library, so the .so depends on nothing but libmujoco.
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "emo.h"

namespace {

const char *const kAttributes[] = {"model", "layout", "qpos", "qvel", "qvel_clip"};
constexpr int kNumAttributes = sizeof kAttributes / sizeof *kAttributes;

// Where the observation comes from: qpos[qpos[i]]..., then qvel[qvel[j]]... clipped to +-clip.
struct Layout {
  std::vector<int> qpos, qvel;
  double clip = std::numeric_limits<double>::infinity();
  size_t dim() const { return qpos.size() + qvel.size(); }
};

std::string config(const mjModel *m, int instance, const char *key) {
  const char *v = mj_getPluginConfig(m, instance, key);
  return v ? std::string(v) : std::string();
}

// Indices 0..n-1 without the first: the v4 observations drop the root's x position.
std::vector<int> range(int from, int to) {
  std::vector<int> r;
  for (int i = from; i < to; i++) r.push_back(i);
  return r;
}

// Whitespace-separated indices in [0, limit); any token that is not one whole index (a
// sign alone, trailing characters, a number past long) refuses the list. (`in >> v` on the
// last token failed with eof set as well, and such a token was dropped without a word.)
bool parse_indices(const std::string &text, long limit, std::vector<int> *out) {
  std::istringstream in(text);
  std::string token;
  while (in >> token) {
    char *end = nullptr;
    errno = 0;
    const long v = std::strtol(token.c_str(), &end, 10);
    if (errno != 0 || end == token.c_str() || *end != '\0' || v < 0 || v >= limit) return false;
    out->push_back(static_cast<int>(v));
  }
  return true;
}

// Reads the layout; on a bad one, warns naming the plugin and returns false.
bool read_layout(const mjModel *m, int instance, const char *plugin, Layout *out) {
  const std::string name = config(m, instance, "layout");
  // The Gymnasium v4 layouts (emo-env's Task::observe): qpos[1:], then qvel, clipped to +-10
  // for Hopper and Walker2d.
  struct Task {
    const char *name;
    int nq, nv;
    double clip;
  };
  const Task tasks[] = {{"halfcheetah", 9, 9, std::numeric_limits<double>::infinity()},
                        {"hopper", 6, 6, 10.0},
                        {"walker2d", 9, 9, 10.0}};
  for (const Task &t : tasks) {
    if (name != t.name) continue;
    // A task layout is fixed: index lists or a clip given beside it would be ignored, so they
    // are refused rather than taken as if they applied.
    for (const char *key : {"qpos", "qvel", "qvel_clip"})
      if (!config(m, instance, key).empty()) {
        mju_warning("%s: `%s` applies to the generic layout only; layout '%s' fixes its observation", plugin, key,
                    t.name);
        return false;
      }
    if (m->nq != t.nq || m->nv != t.nv) {
      mju_warning("%s: layout '%s' needs nq = %d and nv = %d, the model has nq = %ld, nv = %ld", plugin, t.name,
                  t.nq, t.nv, static_cast<long>(m->nq), static_cast<long>(m->nv));
      return false;
    }
    out->qpos = range(1, t.nq);
    out->qvel = range(0, t.nv);
    out->clip = t.clip;
    return true;
  }
  if (name != "generic") {
    mju_warning("%s: layout '%s' is none of halfcheetah, hopper, walker2d, generic", plugin, name.c_str());
    return false;
  }
  if (!parse_indices(config(m, instance, "qpos"), m->nq, &out->qpos) ||
      !parse_indices(config(m, instance, "qvel"), m->nv, &out->qvel) || out->dim() == 0) {
    mju_warning("%s: the generic layout needs `qpos` and `qvel` index lists within nq = %ld, nv = %ld", plugin,
                static_cast<long>(m->nq), static_cast<long>(m->nv));
    return false;
  }
  const std::string clip = config(m, instance, "qvel_clip");
  if (!clip.empty()) {
    char *end = nullptr;
    errno = 0;
    out->clip = std::strtod(clip.c_str(), &end);
    // ERANGE: past double's range (1e999 read as infinity would turn the clip off unasked).
    if (end == clip.c_str() || *end != '\0' || errno == ERANGE || !(out->clip > 0) || std::isinf(out->clip) ||
        std::isspace(static_cast<unsigned char>(clip[0]))) {
      mju_warning("%s: qvel_clip '%s' is not a positive number", plugin, clip.c_str());
      return false;
    }
  }
  return true;
}

// One plugin instance of one mjData: the loaded model and its working buffers, made in init so
// that compute allocates nothing.
struct Instance {
  emo_model *model = nullptr;
  emo_model_info info{};
  Layout layout;
  std::vector<float> obs, act, next_obs, variance, action;
  std::vector<int> targets;  // the sensors or actuators of this instance
  bool warned = false;       // a failing query was reported; reset by the next success
  ~Instance() { emo_model_free(model); }

  // A query's status during the simulation: the first failure of a stretch is reported once
  // (a diverging state fails every step after), naming the status, the detail and what the
  // plugin gives meanwhile (`meanwhile`).
  void report(const char *plugin, emo_status s, const mjData *d, const char *meanwhile) {
    if (s == EMO_STATUS_OK) {
      warned = false;
    } else if (!warned) {
      warned = true;
      mju_warning("%s: the query failed at time %g: %s (%s); %s until a query succeeds", plugin, d->time,
                  emo_status_message(s), emo_last_error(), meanwhile);
    }
  }

  void observe(const mjData *d) {
    size_t k = 0;
    for (int i : layout.qpos) obs[k++] = static_cast<float>(d->qpos[i]);
    for (int i : layout.qvel) obs[k++] = static_cast<float>(mju_clip(d->qvel[i], -layout.clip, layout.clip));
  }
};

// Loads and checks everything an instance needs; warns with the reason and returns null when
// something is missing or wrong (init then fails, and so does mj_makeData / the model compile).
std::unique_ptr<Instance> create(const mjModel *m, int instance, const char *plugin) {
  auto in = std::make_unique<Instance>();
  const std::string path = config(m, instance, "model");
  if (path.empty()) {
    mju_warning("%s: no `model` attribute: add <config key=\"model\" value=\"PATH.emo\"/>", plugin);
    return nullptr;
  }
  emo_status s = emo_model_load_file(path.c_str(), &in->model);
  if (s != EMO_STATUS_OK) {
    mju_warning("%s: cannot load model '%s': %s (%s)", plugin, path.c_str(), emo_status_message(s), emo_last_error());
    return nullptr;
  }
  emo_model_get_info(in->model, &in->info);
  if (!read_layout(m, instance, plugin, &in->layout)) return nullptr;
  if (in->layout.dim() != in->info.obs_dim) {
    mju_warning("%s: the layout gives %zu observation values, model '%s' takes %zu", plugin, in->layout.dim(),
                path.c_str(), in->info.obs_dim);
    return nullptr;
  }
  in->obs.resize(in->info.obs_dim);
  in->act.resize(in->info.act_dim);
  in->next_obs.resize(in->info.obs_dim);
  in->variance.resize(in->info.out_dim);
  in->action.resize(in->info.act_dim);
  return in;
}

Instance *instance_of(const mjData *d, int instance) { return reinterpret_cast<Instance *>(d->plugin_data[instance]); }

void destroy(mjData *d, int instance) {
  delete instance_of(d, instance);
  d->plugin_data[instance] = 0;
}

int no_state(const mjModel *, int) { return 0; }
void no_reset(const mjModel *, mjtNum *, void *, int) {}

// --- emo.uncertainty ---------------------------------------------------------------------------

constexpr char kSensor[] = "emo.uncertainty";

// MuJoCo's C code calls the callbacks: a C++ exception (std::bad_alloc from a buffer) must not
// unwind through it. `body` runs inside a catch-all; an exception is reported and `failed`
// returned.
template <typename F>
int guarded(const char *plugin, int failed, F body) {
  try {
    return body();
  } catch (const std::exception &e) {
    mju_warning("%s: %s", plugin, e.what());
  } catch (...) {
    mju_warning("%s: an unknown C++ exception", plugin);
  }
  return failed;
}

int sensor_dim(const mjModel *m, int instance, int) {
  // u, the penalised reward, then the next observation: its size is the layout's, known without
  // loading the file (init checks it against the model).
  return guarded(kSensor, 0, [&] {
    Layout layout;
    return read_layout(m, instance, kSensor, &layout) ? 2 + static_cast<int>(layout.dim()) : 0;
  });
}

int sensor_init(const mjModel *m, mjData *d, int instance) {
  return guarded(kSensor, -1, [&] {
    std::unique_ptr<Instance> in = create(m, instance, kSensor);
    if (!in) return -1;
    // a is the forces of the first act_dim actuators: with more actuators than the model's
    // actions, which of them are its actions is not known, so that is refused too.
    if (static_cast<size_t>(m->nu) != in->info.act_dim) {
      mju_warning("%s: the model takes %zu actions, the MJCF has %ld actuators (the sensor reads the forces of "
                  "exactly act_dim actuators, in declaration order)",
                  kSensor, in->info.act_dim, static_cast<long>(m->nu));
      return -1;
    }
    for (int i = 0; i < m->nsensor; i++)
      if (m->sensor_plugin[i] == instance) in->targets.push_back(i);
    d->plugin_data[instance] = reinterpret_cast<uintptr_t>(in.release());
    return 0;
  });
}

void sensor_compute(const mjModel *m, mjData *d, int instance, int) {
  Instance *in = instance_of(d, instance);
  in->observe(d);
  // a = the forces of the first act_dim actuators: for Gymnasium's motors (gain 1) the clipped
  // ctrl, for emo.policy actuators the policy's action. Computed before sensors at stage acc.
  for (size_t i = 0; i < in->info.act_dim; i++) in->act[i] = static_cast<float>(d->actuator_force[i]);
  emo_step step;
  emo_status s = emo_model_predict(in->model, in->obs.data(), in->obs.size(), in->act.data(), in->act.size(),
                                   in->next_obs.data(), in->next_obs.size(), in->variance.data(),
                                   in->variance.size(), &step);
  in->report(kSensor, s, d, "the readings are NaN");
  for (int sensor : in->targets) {
    mjtNum *out = d->sensordata + m->sensor_adr[sensor];
    if (s != EMO_STATUS_OK) {
      // A non-finite state or output: NaN readings, visible rather than stale.
      for (size_t k = 0; k < 2 + in->info.obs_dim; k++) out[k] = std::numeric_limits<mjtNum>::quiet_NaN();
      continue;
    }
    out[0] = step.uncertainty;
    out[1] = step.penalised_reward;
    for (size_t k = 0; k < in->info.obs_dim; k++) out[2 + k] = in->next_obs[k];
  }
}

// --- emo.policy --------------------------------------------------------------------------------

constexpr char kPolicy[] = "emo.policy";

int policy_init(const mjModel *m, mjData *d, int instance) {
  return guarded(kPolicy, -1, [&] {
    std::unique_ptr<Instance> in = create(m, instance, kPolicy);
    if (!in) return -1;
    if (!in->info.has_policy) {
      mju_warning("%s: model '%s' holds no policy", kPolicy, config(m, instance, "model").c_str());
      return -1;
    }
    for (int i = 0; i < m->nu; i++)
      if (m->actuator_plugin[i] == instance) in->targets.push_back(i);
    if (in->targets.size() != in->info.act_dim) {
      mju_warning("%s: the policy has %zu actions, the instance has %zu actuators", kPolicy, in->info.act_dim,
                  in->targets.size());
      return -1;
    }
    d->plugin_data[instance] = reinterpret_cast<uintptr_t>(in.release());
    return 0;
  });
}

void policy_compute(const mjModel *, mjData *d, int instance, int) {
  Instance *in = instance_of(d, instance);
  in->observe(d);
  emo_status s = emo_model_act(in->model, in->obs.data(), in->obs.size(), in->action.data(), in->action.size());
  in->report(kPolicy, s, d, "the actuators get no force");
  // Actuators in declaration order take the actions in order; no force on a failed query.
  for (size_t k = 0; k < in->targets.size(); k++)
    d->actuator_force[in->targets[k]] = s == EMO_STATUS_OK ? in->action[k] : 0.0;
}

void register_plugin(const char *name, int capability, int stage, int (*init)(const mjModel *, mjData *, int),
                     void (*compute)(const mjModel *, mjData *, int, int), bool sensor) {
  mjpPlugin p;
  mjp_defaultPlugin(&p);
  p.name = name;
  p.capabilityflags |= capability;
  p.needstage = stage;
  p.nattribute = kNumAttributes;
  p.attributes = kAttributes;
  p.nstate = no_state;
  if (sensor) p.nsensordata = sensor_dim;
  p.init = init;
  p.destroy = destroy;
  p.reset = no_reset;
  p.compute = compute;
  mjp_registerPlugin(&p);
}

}  // namespace

mjPLUGIN_LIB_INIT(emo_plugins) {
  // The plugin reads mjModel/mjData through the struct layouts of the headers it was compiled
  // with: against another MuJoCo they would be wrong, so refuse to register at all.
  if (mj_version() != mjVERSION_HEADER) {
    mju_warning("emo plugins: built for MuJoCo %d, but the loaded libmujoco is %d (%s); not registering",
                mjVERSION_HEADER, mj_version(), mj_versionString());
    return;
  }
  if (emo_abi_version() != EMO_ABI_VERSION) {
    mju_warning("emo plugins: built for emo ABI %d, linked with %u; not registering", EMO_ABI_VERSION,
                emo_abi_version());
    return;
  }
  register_plugin(kSensor, mjPLUGIN_SENSOR, mjSTAGE_ACC, sensor_init, sensor_compute, true);
  register_plugin(kPolicy, mjPLUGIN_ACTUATOR, mjSTAGE_NONE, policy_init, policy_compute, false);
}
