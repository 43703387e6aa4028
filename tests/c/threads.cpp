// The C++17 test of the C ABI: checks predict and act against the Rust API's answers (the
// fixture), then has 8 threads query one shared `const emo_model *` at once and checks that each
// answer is bit for bit the one a single thread got. Usage: threads FIXTURE_DIR
#include <atomic>
#include <cstdio>
#include <cstring>
#include <memory>
#include <thread>
#include <vector>

#include "fixture.h"

namespace {

constexpr int kThreads = 8;
constexpr size_t kQueries = 400;  // per thread

using Model = std::unique_ptr<emo_model, decltype(&emo_model_free)>;

// All outputs of one query, compared with memcmp: sharing a model must change no bit.
struct Answer {
  float next_obs[128];
  float variance[129];
  float action[64];
  emo_step step;
  emo_status predict_status, act_status;
};

// The inputs of query q of thread t: a fixture case, shifted so that threads differ.
void inputs(const fixture &fx, int t, size_t q, std::vector<float> &obs, std::vector<float> &act) {
  size_t c = (q * 7 + static_cast<size_t>(t)) % fx.n;
  float shift = 0.01f * static_cast<float>(t) - 0.002f * static_cast<float>(q % 11);
  for (size_t i = 0; i < fx.obs_dim; i++) obs[i] = fx.obs[c * fx.obs_dim + i] + shift;
  for (size_t i = 0; i < fx.act_dim; i++) act[i] = fx.act[c * fx.act_dim + i] * 0.9f;
}

Answer query(const emo_model *m, const fixture &fx, const std::vector<float> &obs, const std::vector<float> &act) {
  Answer a;
  std::memset(&a, 0, sizeof a);
  a.predict_status = emo_model_predict(m, obs.data(), fx.obs_dim, act.data(), fx.act_dim, a.next_obs, fx.obs_dim,
                                       a.variance, fx.out_dim, &a.step);
  a.act_status = emo_model_act(m, obs.data(), fx.obs_dim, a.action, fx.act_dim);
  return a;
}

// Bit for bit, field by field (a struct's padding bytes need not survive a copy).
bool same(const Answer &x, const Answer &y) {
  auto bits = [](const void *p, const void *q, size_t n) { return std::memcmp(p, q, n) == 0; };
  return bits(x.next_obs, y.next_obs, sizeof x.next_obs) && bits(x.variance, y.variance, sizeof x.variance) &&
         bits(x.action, y.action, sizeof x.action) && bits(&x.step.reward, &y.step.reward, sizeof(float)) &&
         bits(&x.step.uncertainty, &y.step.uncertainty, sizeof(float)) &&
         bits(&x.step.penalised_reward, &y.step.penalised_reward, sizeof(float)) && x.step.done == y.step.done &&
         x.predict_status == y.predict_status && x.act_status == y.act_status;
}

void check_against_rust(const emo_model *m, const fixture &fx) {
  std::vector<float> obs(fx.obs_dim), act(fx.act_dim);
  for (size_t c = 0; c < fx.n; c++) {
    std::memcpy(obs.data(), fx.obs + c * fx.obs_dim, fx.obs_dim * sizeof(float));
    std::memcpy(act.data(), fx.act + c * fx.act_dim, fx.act_dim * sizeof(float));
    Answer a = query(m, fx, obs, act);
    CHECK(a.predict_status == EMO_STATUS_OK && a.act_status == EMO_STATUS_OK, "case %zu: %s", c, emo_last_error());
    check_floats(a.next_obs, fx.next_obs + c * fx.obs_dim, fx.obs_dim, "next_obs", c);
    check_floats(a.variance, fx.variance + c * fx.out_dim, fx.out_dim, "variance", c);
    check_step(&a.step, &fx.steps[c], c);
    check_floats(a.action, fx.action + c * fx.act_dim, fx.act_dim, "action", c);
  }
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: %s FIXTURE_DIR\n", argv[0]);
    return 2;
  }
  fixture fx = fixture_read(argv[1]);
  char path[4096];
  emo_model *raw = nullptr;
  emo_status s = emo_model_load_file(fixture_path(path, sizeof path, argv[1], "model.emo"), &raw);
  if (s != EMO_STATUS_OK) {
    std::fprintf(stderr, "threads.cpp: %s: %s\n", emo_status_message(s), emo_last_error());
    return 2;
  }
  Model owner(raw, &emo_model_free);
  const emo_model *model = owner.get();  // const: the handle every thread shares
  check_against_rust(model, fx);

  // The reference: every thread's queries, answered by this one thread first.
  std::vector<std::vector<Answer>> expected(kThreads, std::vector<Answer>(kQueries));
  {
    std::vector<float> obs(fx.obs_dim), act(fx.act_dim);
    for (int t = 0; t < kThreads; t++)
      for (size_t q = 0; q < kQueries; q++) {
        inputs(fx, t, q, obs, act);
        expected[t][q] = query(model, fx, obs, act);
      }
  }
  std::vector<std::vector<Answer>> got(kThreads, std::vector<Answer>(kQueries));
  std::atomic<int> ready{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; t++)
    threads.emplace_back([&, t] {
      std::vector<float> obs(fx.obs_dim), act(fx.act_dim);
      // Start together, so that the queries really overlap.
      ready.fetch_add(1);
      while (ready.load() < kThreads) std::this_thread::yield();
      for (size_t q = 0; q < kQueries; q++) {
        inputs(fx, t, q, obs, act);
        got[t][q] = query(model, fx, obs, act);
      }
    });
  for (auto &th : threads) th.join();
  size_t differ = 0, failed = 0;
  for (int t = 0; t < kThreads; t++)
    for (size_t q = 0; q < kQueries; q++) {
      if (!same(got[t][q], expected[t][q])) differ++;
      // Every query answered: failures alike on both sides (outputs left as zeros) would
      // otherwise compare equal.
      for (const Answer *a : {&got[t][q], &expected[t][q]})
        if (a->predict_status != EMO_STATUS_OK || a->act_status != EMO_STATUS_OK) failed++;
    }
  CHECK(differ == 0, "%zu of %zu answers from 8 threads differ from one thread's", differ, kThreads * kQueries);
  CHECK(failed == 0, "%zu of %zu queries failed", failed, 2 * kThreads * kQueries);

  fixture_free(&fx);
  if (emo_test_failures) {
    std::fprintf(stderr, "threads.cpp: %d checks failed\n", emo_test_failures);
    return 1;
  }
  std::printf("threads.cpp: fixture agrees; %d threads x %zu queries on one model match one thread bit for bit\n",
              kThreads, kQueries);
  return 0;
}
