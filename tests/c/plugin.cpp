// The MuJoCo plugin test: loads libemo_mujoco_plugin.so with mj_loadPluginLibrary, runs
// Gymnasium's half_cheetah.xml with its motors replaced by emo.policy actuators and an
// emo.uncertainty sensor for 1000 steps, and checks at every step that the sensor reads what the
// C ABI (emo-core) predicts for the same v4 observation and action, and that the actuators carry
// the policy's action. Then: a missing model, a wrong layout and no `model` attribute must each
// fail the compile with a message naming the problem.
// Usage: plugin PLUGIN_SO HALF_CHEETAH_XML FIXTURE_DIR
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "fixture.h"

namespace {

std::string warnings;  // everything mju_warning said, for the failure-message checks
void capture_warning(const char *msg) { warnings += std::string(msg) + "\n"; }

std::string read_text(const char *path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

void replace_all(std::string &s, const std::string &from, const std::string &to) {
  for (size_t at = s.find(from); at != std::string::npos; at = s.find(from, at + to.size())) s.replace(at, from.size(), to);
}

// half_cheetah.xml with both plugins: each <motor> of the actuator section becomes an emo.policy
// actuator (same joint, gear and name), and a sensor reads emo.uncertainty.
std::string patched(const std::string &xml, const std::string &model, const std::string &layout, bool with_model = true) {
  std::string out = xml;
  size_t act = out.find("<actuator>");
  std::string head = out.substr(0, act), tail = out.substr(act);
  replace_all(tail, "<motor ", "<plugin instance=\"policy\" ");
  std::string cfg = (with_model ? "<config key=\"model\" value=\"" + model + "\"/>" : std::string()) +
                    "<config key=\"layout\" value=\"" + layout + "\"/>";
  std::string extension = "<extension><plugin plugin=\"emo.uncertainty\"><instance name=\"u\">" + cfg +
                          "</instance></plugin><plugin plugin=\"emo.policy\"><instance name=\"policy\">" + cfg +
                          "</instance></plugin></extension><sensor><plugin name=\"emo_u\" instance=\"u\"/></sensor>";
  replace_all(tail, "</mujoco>", extension + "</mujoco>");
  return head + tail;
}

mjModel *compile(const std::string &xml, const std::string &dir, char *error, int len) {
  std::string path = dir + "/half_cheetah_emo.xml";
  std::ofstream(path) << xml;
  return mj_loadXML(path.c_str(), nullptr, error, len);
}

// A bad configuration: the compile fails, and the error or warnings name `needle`.
void expect_refused(const std::string &xml, const std::string &dir, const char *needle, const char *what) {
  char error[1024] = "";
  warnings.clear();
  mjModel *m = compile(xml, dir, error, sizeof error);
  std::string said = std::string(error) + "\n" + warnings;
  CHECK(m == nullptr, "%s: the model compiled", what);
  CHECK(said.find(needle) != std::string::npos, "%s: the message lacks '%s': %s", what, needle, said.c_str());
  if (m) mj_deleteModel(m);
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s PLUGIN_SO HALF_CHEETAH_XML FIXTURE_DIR\n", argv[0]);
    return 2;
  }
  mju_user_warning = capture_warning;
  mj_loadPluginLibrary(argv[1]);
  CHECK(mjp_getPlugin("emo.uncertainty", nullptr) && mjp_getPlugin("emo.policy", nullptr),
        "plugins not registered: %s", warnings.c_str());
  const std::string dir = argv[3], model_path = dir + "/model.emo", xml = read_text(argv[2]);
  CHECK(!xml.empty(), "cannot read %s", argv[2]);

  char error[1024] = "";
  mjModel *m = compile(patched(xml, model_path, "halfcheetah"), dir, error, sizeof error);
  if (!m) {
    std::fprintf(stderr, "plugin.cpp: compile failed: %s\n%s", error, warnings.c_str());
    return 1;
  }
  mjData *d = mj_makeData(m);
  emo_model *emo = nullptr;
  emo_status s = emo_model_load_file(model_path.c_str(), &emo);
  if (s != EMO_STATUS_OK || !d) {
    std::fprintf(stderr, "plugin.cpp: load %s: %s\n", model_path.c_str(), emo_last_error());
    return 1;
  }
  emo_model_info info{};
  s = emo_model_get_info(emo, &info);
  CHECK(s == EMO_STATUS_OK, "get_info: %s", emo_last_error());
  CHECK(m->nsensordata == static_cast<long>(2 + info.obs_dim), "nsensordata %ld", static_cast<long>(m->nsensordata));

  std::vector<float> obs(info.obs_dim), action(info.act_dim), next_obs(info.obs_dim), variance(info.out_dim);
  const double x0 = d->qpos[0];
  double largest_action = 0;
  const int steps = 1000;
  for (int t = 0; t < steps && emo_test_failures < 20; t++) {
    // HalfCheetah-v4's observation of the state the step starts from: qpos[1:], then qvel.
    for (int i = 1; i < m->nq; i++) obs[i - 1] = static_cast<float>(d->qpos[i]);
    for (int i = 0; i < m->nv; i++) obs[m->nq - 1 + i] = static_cast<float>(d->qvel[i]);
    s = emo_model_act(emo, obs.data(), obs.size(), action.data(), action.size());
    CHECK(s == EMO_STATUS_OK, "act at step %d: %s", t, emo_last_error());
    emo_step want;
    s = emo_model_predict(emo, obs.data(), obs.size(), action.data(), action.size(), next_obs.data(), next_obs.size(),
                          variance.data(), variance.size(), &want);
    CHECK(s == EMO_STATUS_OK, "predict at step %d: %s", t, emo_last_error());
    mj_step(m, d);  // the plugins compute on the pre-step state, as the checks above did
    for (size_t k = 0; k < info.act_dim; k++) {
      CHECK(d->actuator_force[k] == action[k], "step %d actuator %zu: force %.9g, policy %.9g", t, k,
            d->actuator_force[k], static_cast<double>(action[k]));
      largest_action = std::fmax(largest_action, std::fabs(static_cast<double>(action[k])));
    }
    const mjtNum *u = d->sensordata + m->sensor_adr[0];
    CHECK(u[0] == want.uncertainty, "step %d: sensor u %.9g, emo-core %.9g", t, u[0], (double)want.uncertainty);
    CHECK(u[1] == want.penalised_reward, "step %d: sensor r~ %.9g, emo-core %.9g", t, u[1],
          (double)want.penalised_reward);
    for (size_t k = 0; k < info.obs_dim; k++)
      CHECK(u[2 + k] == next_obs[k], "step %d: sensor next_obs[%zu] %.9g, emo-core %.9g", t, k, u[2 + k],
            (double)next_obs[k]);
  }
  const double moved = std::fabs(d->qpos[0] - x0);
  CHECK(largest_action > 1e-3, "the policy's actions are all ~0 (largest %g)", largest_action);
  CHECK(moved > 1e-2, "the policy did not move the cheetah (root x moved %g)", moved);
  std::printf("plugin.cpp: %d steps; sensor = emo-core, actuators = policy (|a| up to %.3f, root x moved %.3f)\n",
              steps, largest_action, moved);
  // A state the model cannot take (NaN): NaN readings and no force, each plugin saying so once
  // per failing stretch, not once a step.
  auto count = [](const std::string &text, const std::string &what) {
    size_t n = 0;
    for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) n++;
    return n;
  };
  warnings.clear();
  d->qvel[0] = std::nan("");
  mj_forward(m, d);
  mj_forward(m, d);
  CHECK(std::isnan(d->sensordata[m->sensor_adr[0]]), "a NaN state gave the reading %g", d->sensordata[m->sensor_adr[0]]);
  for (int k = 0; k < m->nu; k++) CHECK(d->actuator_force[k] == 0, "a NaN state gave actuator %d a force", k);
  CHECK(count(warnings, "emo.uncertainty: the query failed") == 1 && count(warnings, "emo.policy: the query failed") == 1 &&
            warnings.find("NaN or infinity") != std::string::npos,
        "a failing stretch of two steps is not reported once by each plugin: %s", warnings.c_str());
  d->qvel[0] = 0;
  mj_forward(m, d);
  CHECK(!std::isnan(d->sensordata[m->sensor_adr[0]]), "the reading stayed NaN after the state recovered");
  d->qvel[0] = std::nan("");
  mj_forward(m, d);
  CHECK(count(warnings, "emo.uncertainty: the query failed") == 2, "a second failing stretch is not reported: %s",
        warnings.c_str());
  mj_deleteData(d);
  mj_deleteModel(m);
  emo_model_free(emo);

  // A clear message, not a silent failure.
  const std::string missing = dir + "/no-such-model.emo";
  expect_refused(patched(xml, missing, "halfcheetah"), dir, "no-such-model.emo", "missing model");
  expect_refused(patched(xml, missing, "halfcheetah"), dir, "could not be read", "missing model's reason");
  expect_refused(patched(xml, dir + "/cases.txt", "halfcheetah"), dir, "not an .emo file", "not a model");
  expect_refused(patched(xml, model_path, "hopper"), dir, "layout 'hopper' needs nq = 6", "wrong layout");
  expect_refused(patched(xml, model_path, "quadruped"), dir, "none of halfcheetah", "unknown layout");
  expect_refused(patched(xml, model_path, "halfcheetah", false), dir, "no `model` attribute", "no model attribute");
  // A seventh actuator: which six are the model's actions is not known, so the sensor refuses.
  std::string extra = patched(xml, model_path, "halfcheetah");
  replace_all(extra, "<actuator>", "<actuator><motor name=\"extra\" joint=\"bthigh\" gear=\"1\"/>");
  expect_refused(extra, dir, "the MJCF has 7 actuators", "an actuator more than the model's actions");
  // Keys the chosen layout does not read, and a clip past double's range.
  expect_refused(patched(xml, model_path, "halfcheetah\"/><config key=\"qvel_clip\" value=\"5"), dir,
                 "`qvel_clip` applies to the generic layout only", "a clip beside a task layout");
  // The generic layout's index lists: halfcheetah's own (qpos 1..8, qvel 0..8) compile; a list
  // with a token that is not an index is refused, even where the rest would have the model's
  // 17 values (a parser that stopped at it once dropped it silently).
  auto generic = [&](const std::string &qpos) {
    return patched(xml, model_path,
                   "generic\"/><config key=\"qpos\" value=\"" + qpos +
                       "\"/><config key=\"qvel\" value=\"0 1 2 3 4 5 6 7 8");
  };
  {
    char error[1024] = "";
    mjModel *ok = compile(generic("1 2 3 4 5 6 7 8"), dir, error, sizeof error);
    CHECK(ok != nullptr, "the generic layout of halfcheetah's indices: %s", error);
    if (ok) mj_deleteModel(ok);
  }
  const char *generic_needle = "the generic layout needs `qpos` and `qvel` index lists";
  expect_refused(generic("1 2 3 4 5 6 7 8 -"), dir, generic_needle, "a trailing non-index");
  expect_refused(generic("1 2 3 4 5 6 7 8 99999999999999999999"), dir, generic_needle, "an index past long");
  expect_refused(generic("1 2 3 4 5 6 7 8x"), dir, generic_needle, "an index with a tail");
  expect_refused(patched(xml, model_path,
                         "generic\"/><config key=\"qpos\" value=\"1 2 3 4 5 6 7 8\"/><config key=\"qvel\" "
                         "value=\"0 1 2 3 4 5 6 7 8\"/><config key=\"qvel_clip\" value=\"1e999"),
                 dir, "qvel_clip '1e999' is not a positive number", "a clip past double's range");
  if (emo_test_failures) {
    std::fprintf(stderr, "plugin.cpp: %d checks failed\n", emo_test_failures);
    return 1;
  }
  std::printf("plugin.cpp: a NaN state is reported once a stretch; a missing model, a non-model file, a wrong or "
              "unknown layout, no model attribute, an extra actuator, a key the layout ignores, bad generic index "
              "lists and an out-of-range clip are refused with their reason\n");
  return 0;
}
