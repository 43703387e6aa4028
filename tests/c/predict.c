/*
 * The C11 test of the C ABI: loads the fixture's model from a path and from memory, and checks
 * emo_model_predict, emo_model_predict_batch and emo_model_act against the answers the Rust API
 * gave for the same file and inputs (fixture.h). Usage: predict FIXTURE_DIR
 */
#include "fixture.h"

static void check_one_by_one(const emo_model *model, const fixture *fx) {
  const size_t d = fx->obs_dim, a = fx->act_dim, o = fx->out_dim;
  float next_obs[128], variance[129], action[64];
  for (size_t i = 0; i < fx->n; i++) {
    emo_step step;
    emo_status s = emo_model_predict(model, fx->obs + i * d, d, fx->act + i * a, a, next_obs, d, variance, o, &step);
    CHECK(s == EMO_STATUS_OK, "predict case %zu: %s (%s)", i, emo_status_message(s), emo_last_error());
    check_floats(next_obs, fx->next_obs + i * d, d, "next_obs", i);
    check_floats(variance, fx->variance + i * o, o, "variance", i);
    check_step(&step, &fx->steps[i], i);
    s = emo_model_act(model, fx->obs + i * d, d, action, a);
    CHECK(s == EMO_STATUS_OK, "act case %zu: %s (%s)", i, emo_status_message(s), emo_last_error());
    check_floats(action, fx->action + i * a, a, "action", i);
  }
}

static void check_batch(const emo_model *model, const fixture *fx) {
  const size_t n = fx->n, d = fx->obs_dim, a = fx->act_dim, o = fx->out_dim;
  float *next_obs = (float *)fixture_alloc(n * d, sizeof(float));
  float *variance = (float *)fixture_alloc(n * o, sizeof(float));
  emo_step *steps = (emo_step *)fixture_alloc(n, sizeof(emo_step));
  emo_status s = emo_model_predict_batch(model, n, fx->obs, n * d, fx->act, n * a, next_obs, n * d, variance, n * o,
                                         steps);
  CHECK(s == EMO_STATUS_OK, "batch: %s (%s)", emo_status_message(s), emo_last_error());
  for (size_t i = 0; i < n; i++) {
    check_floats(next_obs + i * d, fx->next_obs + i * d, d, "batch next_obs", i);
    check_floats(variance + i * o, fx->variance + i * o, o, "batch variance", i);
    check_step(&steps[i], &fx->steps[i], i);
  }
  /* In place: next_obs may be obs itself. */
  float *state = (float *)fixture_alloc(n * d, sizeof(float));
  memcpy(state, fx->obs, n * d * sizeof(float));
  s = emo_model_predict_batch(model, n, state, n * d, fx->act, n * a, state, n * d, variance, n * o, steps);
  CHECK(s == EMO_STATUS_OK, "in-place batch: %s (%s)", emo_status_message(s), emo_last_error());
  for (size_t i = 0; i < n; i++) check_floats(state + i * d, fx->next_obs + i * d, d, "in-place next_obs", i);
  free(state);
  free(next_obs);
  free(variance);
  free(steps);
}

int main(int argc, char **argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s FIXTURE_DIR\n", argv[0]);
    return 2;
  }
  CHECK(emo_abi_version() == EMO_ABI_VERSION, "library ABI %u, header %d", emo_abi_version(), EMO_ABI_VERSION);
  CHECK(strlen(emo_version()) >= 5, "version '%s'", emo_version());
  fixture fx = fixture_read(argv[1]);
  char path[4096];
  fixture_path(path, sizeof path, argv[1], "model.emo");

  emo_model *from_file = NULL;
  emo_status s = emo_model_load_file(path, &from_file);
  CHECK(s == EMO_STATUS_OK && from_file, "load_file %s: %s (%s)", path, emo_status_message(s), emo_last_error());

  size_t len = 0;
  unsigned char *bytes = read_bytes(path, &len);
  CHECK(bytes != NULL, "cannot read %s", path);
  emo_model *from_memory = NULL;
  s = emo_model_load(bytes, len, &from_memory);
  CHECK(s == EMO_STATUS_OK && from_memory, "load: %s (%s)", emo_status_message(s), emo_last_error());
  /* The handle owns a copy: the caller's buffer may go at once. */
  memset(bytes, 0, len);
  free(bytes);

  if (from_file && from_memory) {
    emo_model_info info;
    s = emo_model_get_info(from_file, &info);
    CHECK(s == EMO_STATUS_OK, "info: %s", emo_status_message(s));
    CHECK(info.obs_dim == fx.obs_dim && info.act_dim == fx.act_dim && info.out_dim == fx.out_dim && info.has_policy,
          "info %zu %zu %zu %d", info.obs_dim, info.act_dim, info.out_dim, info.has_policy);
    check_one_by_one(from_file, &fx);
    check_one_by_one(from_memory, &fx);
    check_batch(from_memory, &fx);
  }
  emo_model_free(from_file);
  emo_model_free(from_memory);
  fixture_free(&fx);
  if (emo_test_failures) {
    fprintf(stderr, "predict.c: %d checks failed\n", emo_test_failures);
    return 1;
  }
  printf("predict.c: %zu cases of predict, predict_batch and act agree with emo-core\n", fx.n);
  return 0;
}
