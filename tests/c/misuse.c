/*
 * The C11 misuse test: NULL for every pointer argument of every call, wrong lengths, empty,
 * truncated, garbage, bad-CRC, wrong-version, invalid and too-long files, non-finite inputs and
 * outputs (of the network, of the reward, of the policy).
 * Each must return its own status code, with a message and a detail, write no out-parameter,
 * and never crash (the driver also runs this under ASan + UBSan and valgrind).
 * Usage: misuse FIXTURE_DIR
 */
#include <ctype.h>

#include "fixture.h"

/* A value no call writes: out-parameters must keep it when a call fails. */
#define SENTINEL 12345.0f

/* A failure of this test's own, whose detail names MARKER: made before each EXPECT'd call, so
 * that a failing call which recorded no detail of its own is seen (the detail of an earlier
 * failure would otherwise still be there: successes and silent failures leave it alone). */
#define MARKER "emo-misuse-marker"
static void mark_detail(void) {
  emo_model *ignored = NULL;
  (void)emo_model_load_file("/nonexistent/" MARKER, &ignored);
}

/* `call` must return `want`, with its code's own message and a detail of its own. */
#define EXPECT(call, want)                                                                         \
  do {                                                                                             \
    mark_detail();                                                                                 \
    emo_status got_ = (call);                                                                      \
    CHECK(got_ == (want), "%s returned %d (%s), want %d", #call, (int)got_, emo_status_message(got_), \
          (int)(want));                                                                            \
    CHECK(strstr(emo_status_message(got_), "unknown") == NULL, "no message of its own for %d", (int)got_); \
    CHECK(got_ == EMO_STATUS_OK || (strlen(emo_last_error()) > 0 && strstr(emo_last_error(), MARKER) == NULL), \
          "no detail of its own after %s (detail '%s')", #call, emo_last_error());                 \
  } while (0)

static int is_name_char(char c) { return isalnum((unsigned char)c) || c == '_'; }

/* Whether `word` is in `text` as a whole name: "obs" is not in "next_obs buffer". */
static int has_word(const char *text, const char *word) {
  size_t n = strlen(word);
  for (const char *at = strstr(text, word); at; at = strstr(at + 1, word)) {
    int starts = at == text || !is_name_char(at[-1]) || !is_name_char(word[0]);
    int ends = !is_name_char(at[n]) || !is_name_char(word[n - 1]);
    if (starts && ends) return 1;
  }
  return 0;
}

/* The detail of the last failure must mention `word`, as a whole name. */
#define EXPECT_DETAIL(word) CHECK(has_word(emo_last_error(), (word)), "detail '%s' lacks '%s'", emo_last_error(), (word))

static void fill(float *xs, size_t n, float v) {
  for (size_t i = 0; i < n; i++) xs[i] = v;
}

static int all_are(const float *xs, size_t n, float v) {
  for (size_t i = 0; i < n; i++)
    if (!(xs[i] == v)) return 0;
  return 1;
}

/* CRC-32 as the format (and zlib) computes it, to forge files whose checksum is right. */
static uint32_t crc32(const unsigned char *p, size_t n) {
  static uint32_t table[256];
  if (!table[1])
    for (uint32_t i = 0; i < 256; i++) {
      uint32_t c = i;
      for (int k = 0; k < 8; k++) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      table[i] = c;
    }
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; i++) c = table[(c ^ p[i]) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

/* Rewrites the last four bytes as the CRC-32 of the rest. */
static void reseal(unsigned char *p, size_t n) {
  uint32_t c = crc32(p, n - 4);
  for (int k = 0; k < 4; k++) p[n - 4 + k] = (unsigned char)(c >> (8 * k));
}

/* Loading `bytes` must fail with `want` and leave `out` alone. */
static void expect_load(const unsigned char *bytes, size_t len, emo_status want, const char *what) {
  emo_model *m = (emo_model *)&m; /* a non-NULL value the call must not overwrite */
  emo_model *const before = m;
  emo_status s = emo_model_load(bytes, len, &m);
  CHECK(s == want, "%s (%zu bytes): got %d (%s: %s), want %d", what, len, (int)s, emo_status_message(s),
        emo_last_error(), (int)want);
  CHECK(m == before, "%s: out written on failure", what);
  if (s == EMO_STATUS_OK && m != before) emo_model_free(m);
}

static void null_arguments(const emo_model *m, const char *path, const unsigned char *bytes, size_t len) {
  float obs[17] = {0}, act[6] = {0}, next_obs[17], variance[18], action[6];
  emo_step step = {SENTINEL, SENTINEL, SENTINEL, true};
  /* A non-NULL value no call writes: a failing load that wrote NULL would be seen. */
  static char untouched_storage;
  emo_model *const untouched = (emo_model *)(void *)&untouched_storage;
  emo_model *out = untouched;
  emo_model_info info = {7, 7, 7, false};
  EXPECT(emo_model_load(NULL, len, &out), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("bytes");
  EXPECT(emo_model_load(NULL, 0, &out), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_load(bytes, len, NULL), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("out");
  EXPECT(emo_model_load_file(NULL, &out), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("path");
  EXPECT(emo_model_load_file(path, NULL), EMO_STATUS_NULL_ARGUMENT);
  CHECK(out == untouched, "load wrote its out-parameter on failure");
  emo_model_free(NULL);
  EXPECT(emo_model_get_info(NULL, &info), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("model");
  EXPECT(emo_model_get_info(m, NULL), EMO_STATUS_NULL_ARGUMENT);
  CHECK(info.obs_dim == 7 && info.act_dim == 7 && info.out_dim == 7 && !info.has_policy, "info written on failure");

  fill(next_obs, 17, SENTINEL);
  fill(variance, 18, SENTINEL);
  fill(action, 6, SENTINEL);
  EXPECT(emo_model_predict(NULL, obs, 17, act, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict(m, NULL, 17, act, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("obs");
  EXPECT(emo_model_predict(m, obs, 17, NULL, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("act");
  EXPECT(emo_model_predict(m, obs, 17, act, 6, NULL, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("next_obs");
  EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, NULL, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("variance");
  EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, 18, NULL), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("`step`");
  EXPECT(emo_model_predict_batch(NULL, 1, obs, 17, act, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict_batch(m, 1, NULL, 17, act, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict_batch(m, 1, obs, 17, NULL, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict_batch(m, 1, obs, 17, act, 6, NULL, 17, variance, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict_batch(m, 1, obs, 17, act, 6, next_obs, 17, NULL, 18, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict_batch(m, 1, obs, 17, act, 6, next_obs, 17, variance, 18, NULL), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_predict_batch(m, 0, NULL, 0, act, 0, next_obs, 0, variance, 0, &step), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_act(NULL, obs, 17, action, 6), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_act(m, NULL, 17, action, 6), EMO_STATUS_NULL_ARGUMENT);
  EXPECT(emo_model_act(m, obs, 17, NULL, 6), EMO_STATUS_NULL_ARGUMENT);
  EXPECT_DETAIL("action");
  CHECK(all_are(next_obs, 17, SENTINEL) && all_are(variance, 18, SENTINEL) && all_are(action, 6, SENTINEL) &&
            step.reward == SENTINEL,
        "an out-parameter was written by a failing call");
  /* A float * taken at an odd byte of a buffer: refused by name, nothing written (reading
     through it would be undefined behaviour, and abort a debug build). */
  static _Alignas(16) unsigned char raw[4 * 40 + 1];
  memset(raw, 0, sizeof raw);
  float *odd = (float *)(void *)(raw + 1);
  EXPECT(emo_model_predict(m, odd, 17, act, 6, next_obs, 17, variance, 18, &step), EMO_STATUS_MISALIGNED_ARGUMENT);
  EXPECT_DETAIL("`obs`");
  EXPECT(emo_model_predict(m, obs, 17, act, 6, odd, 17, variance, 18, &step), EMO_STATUS_MISALIGNED_ARGUMENT);
  EXPECT_DETAIL("`next_obs`");
  EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, 18, (emo_step *)(void *)(raw + 1)),
         EMO_STATUS_MISALIGNED_ARGUMENT);
  EXPECT_DETAIL("`step`");
  EXPECT(emo_model_act(m, odd, 17, action, 6), EMO_STATUS_MISALIGNED_ARGUMENT);
  EXPECT_DETAIL("aligned to 4 bytes");
  CHECK(all_are(next_obs, 17, SENTINEL) && all_are(action, 6, SENTINEL) && step.reward == SENTINEL,
        "an out-parameter was written by a call with a misaligned pointer");
}

static void wrong_lengths(const emo_model *m) {
  float obs[40] = {0}, act[20] = {0}, next_obs[40], variance[40], action[20];
  emo_step steps[2] = {{SENTINEL, SENTINEL, SENTINEL, true}, {SENTINEL, SENTINEL, SENTINEL, true}};
  fill(next_obs, 40, SENTINEL);
  fill(variance, 40, SENTINEL);
  fill(action, 20, SENTINEL);
  const size_t bad_obs[] = {0, 16, 18, 34}, bad_act[] = {0, 5, 7}, bad_var[] = {0, 17, 19};
  for (size_t i = 0; i < sizeof bad_obs / sizeof *bad_obs; i++) {
    EXPECT(emo_model_predict(m, obs, bad_obs[i], act, 6, next_obs, 17, variance, 18, steps), EMO_STATUS_ARG_LENGTH);
    EXPECT_DETAIL("obs");
    EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, bad_obs[i], variance, 18, steps), EMO_STATUS_ARG_LENGTH);
    EXPECT_DETAIL("next_obs");
    EXPECT(emo_model_act(m, obs, bad_obs[i], action, 6), EMO_STATUS_ARG_LENGTH);
  }
  for (size_t i = 0; i < sizeof bad_act / sizeof *bad_act; i++) {
    EXPECT(emo_model_predict(m, obs, 17, act, bad_act[i], next_obs, 17, variance, 18, steps), EMO_STATUS_ARG_LENGTH);
    EXPECT_DETAIL("act");
    EXPECT(emo_model_act(m, obs, 17, action, bad_act[i]), EMO_STATUS_ARG_LENGTH);
    EXPECT_DETAIL("action");
  }
  for (size_t i = 0; i < sizeof bad_var / sizeof *bad_var; i++) {
    EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, bad_var[i], steps), EMO_STATUS_ARG_LENGTH);
    EXPECT_DETAIL("variance");
  }
  /* Batches: each array must be n rows long. */
  EXPECT(emo_model_predict_batch(m, 2, obs, 17, act, 12, next_obs, 34, variance, 36, steps), EMO_STATUS_ARG_LENGTH);
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 6, next_obs, 34, variance, 36, steps), EMO_STATUS_ARG_LENGTH);
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, next_obs, 17, variance, 36, steps), EMO_STATUS_ARG_LENGTH);
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, next_obs, 34, variance, 18, steps), EMO_STATUS_ARG_LENGTH);
  EXPECT(emo_model_predict_batch(m, 1, obs, 34, act, 12, next_obs, 34, variance, 36, steps), EMO_STATUS_ARG_LENGTH);
  EXPECT(emo_model_predict_batch(m, 0, obs, 17, act, 6, next_obs, 17, variance, 18, steps), EMO_STATUS_ARG_LENGTH);
  /* Row counts whose arrays could not exist: an error, never an overflowing length. */
  EXPECT(emo_model_predict_batch(m, SIZE_MAX / 2, obs, 17, act, 6, next_obs, 17, variance, 18, steps),
         EMO_STATUS_ARG_LENGTH);
  EXPECT(emo_model_predict_batch(m, SIZE_MAX / 17 + 1, obs, 0, act, 0, next_obs, 0, variance, 0, steps),
         EMO_STATUS_ARG_LENGTH);
  EXPECT_DETAIL("overflow");
  CHECK(all_are(next_obs, 40, SENTINEL) && all_are(variance, 40, SENTINEL) && all_are(action, 20, SENTINEL) &&
            steps[0].reward == SENTINEL && steps[1].reward == SENTINEL,
        "an out-parameter was written by a failing call");
  /* n = 0 with empty arrays is a batch of nothing: success, nothing written. */
  EXPECT(emo_model_predict_batch(m, 0, obs, 0, act, 0, next_obs, 0, variance, 0, steps), EMO_STATUS_OK);
  CHECK(all_are(next_obs, 40, SENTINEL) && steps[0].reward == SENTINEL, "an empty batch wrote");
}

/* Outputs over inputs or over each other: refused by name, nothing written; next_obs == obs is
 * stepping in place and answers as separate arrays do. */
static void overlapping(const emo_model *m) {
  float obs[34], obs0[34], act[12], next_obs[34], variance[36], want_next[34];
  emo_step steps[2] = {{SENTINEL, SENTINEL, SENTINEL, true}, {SENTINEL, SENTINEL, SENTINEL, true}};
  for (size_t i = 0; i < 34; i++) obs[i] = 0.01f * (float)i;
  memcpy(obs0, obs, sizeof obs);
  fill(act, 12, 0.2f);
  fill(next_obs, 34, SENTINEL);
  fill(variance, 36, SENTINEL);
  EXPECT(emo_model_predict(m, obs, 17, act, 6, variance, 17, variance, 18, steps), EMO_STATUS_OVERLAPPING_ARGUMENTS);
  EXPECT_DETAIL("`next_obs`");
  EXPECT_DETAIL("`variance`");
  EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, 18, (emo_step *)(void *)variance),
         EMO_STATUS_OVERLAPPING_ARGUMENTS);
  EXPECT_DETAIL("`step`");
  /* A batch whose row 0 output would land on row 1's input. */
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, obs + 17, 34, variance, 36, steps),
         EMO_STATUS_OVERLAPPING_ARGUMENTS);
  CHECK(all_are(next_obs, 34, SENTINEL) && all_are(variance, 36, SENTINEL) && steps[0].reward == SENTINEL &&
            memcmp(obs, obs0, sizeof obs) == 0,
        "an out-parameter was written by a call with overlapping arrays");
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, next_obs, 34, variance, 36, steps), EMO_STATUS_OK);
  memcpy(want_next, next_obs, sizeof want_next);
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, obs, 34, variance, 36, steps), EMO_STATUS_OK);
  CHECK(memcmp(obs, want_next, sizeof want_next) == 0, "stepping in place answered otherwise");
}

static void non_finite(const emo_model *m, const emo_model *no_policy, const emo_model *act_overflow) {
  float obs[34] = {0}, act[12] = {0}, next_obs[34], variance[36], action[6];
  emo_step steps[2] = {{SENTINEL, SENTINEL, SENTINEL, true}, {SENTINEL, SENTINEL, SENTINEL, true}};
  fill(next_obs, 34, SENTINEL);
  fill(variance, 36, SENTINEL);
  fill(action, 6, SENTINEL);
  const float bad[] = {NAN, INFINITY, -INFINITY};
  for (size_t k = 0; k < 3; k++) {
    obs[16] = bad[k];
    EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, 18, steps), EMO_STATUS_NON_FINITE_INPUT);
    EXPECT_DETAIL("obs[16]");
    EXPECT(emo_model_act(m, obs, 17, action, 6), EMO_STATUS_NON_FINITE_INPUT);
    obs[16] = 0;
    act[2] = bad[k];
    EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, 18, steps), EMO_STATUS_NON_FINITE_INPUT);
    EXPECT_DETAIL("act[2]");
    act[2] = 0;
    /* In a batch, a NaN in the last row fails the call before the first row is written. */
    act[6 + 5] = bad[k];
    EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, next_obs, 34, variance, 36, steps),
           EMO_STATUS_NON_FINITE_INPUT);
    EXPECT_DETAIL("act[11]");
    act[6 + 5] = 0;
  }
  CHECK(all_are(next_obs, 34, SENTINEL) && all_are(variance, 36, SENTINEL) && all_are(action, 6, SENTINEL) &&
            steps[0].reward == SENTINEL,
        "an out-parameter was written by a failing call");
  /* Finite inputs so large that the dynamics network overflows. */
  fill(obs, 34, 3e38f);
  EXPECT(emo_model_predict(m, obs, 17, act, 6, next_obs, 17, variance, 18, steps), EMO_STATUS_NON_FINITE_OUTPUT);
  CHECK(all_are(next_obs, 17, SENTINEL) && all_are(variance, 18, SENTINEL), "written on a non-finite output");
  /* A finite network whose answer overflows: the velocity reward y - 0.1 |a|^2 of a = 2e19 (the
   * fixture checks that model.emo's network stays finite on it). Alone, and as row 1 of a
   * batch: row 0 is written, row 1 is not. */
  fill(obs, 34, 0.1f);
  fill(act, 12, 0.1f);
  fill(act + 6, 6, 2e19f);
  EXPECT(emo_model_predict(m, obs, 17, act + 6, 6, next_obs, 17, variance, 18, steps), EMO_STATUS_NON_FINITE_OUTPUT);
  CHECK(all_are(next_obs, 34, SENTINEL) && all_are(variance, 36, SENTINEL) && steps[0].reward == SENTINEL,
        "written on an overflowing reward");
  EXPECT(emo_model_predict_batch(m, 2, obs, 34, act, 12, next_obs, 34, variance, 36, steps),
         EMO_STATUS_NON_FINITE_OUTPUT);
  EXPECT_DETAIL("row 1");
  CHECK(!all_are(next_obs, 17, SENTINEL) && isfinite(steps[0].reward) && steps[0].reward != SENTINEL,
        "row 0 of the batch was not written");
  CHECK(all_are(next_obs + 17, 17, SENTINEL) && all_are(variance + 18, 18, SENTINEL) && steps[1].reward == SENTINEL,
        "the failing row 1 was written");
  /* A policy whose head overflows to inf - inf = NaN, which tanh keeps (actoverflow.emo). */
  fill(obs, 34, 0.0f);
  obs[0] = obs[1] = 1e30f;
  EXPECT(emo_model_act(act_overflow, obs, 17, action, 6), EMO_STATUS_NON_FINITE_OUTPUT);
  CHECK(all_are(action, 6, SENTINEL), "act wrote a non-finite action");
  fill(obs, 34, 0.0f);
  EXPECT(emo_model_act(act_overflow, obs, 17, action, 6), EMO_STATUS_OK);
  fill(action, 6, SENTINEL);
  EXPECT(emo_model_act(no_policy, obs, 17, action, 6), EMO_STATUS_NO_POLICY);
  CHECK(all_are(action, 6, SENTINEL), "act wrote without a policy");
}

static void bad_files(const char *dir, const unsigned char *good, size_t len) {
  char path[4096];
  unsigned char *copy = (unsigned char *)fixture_alloc(len + 16, 1);
  const unsigned char empty[1] = {0};
  expect_load(empty, 0, EMO_STATUS_TRUNCATED, "empty");
  /* Every cut inside the header and checksum, then a sample through the body (each load
   * computes a CRC over the whole prefix: every length would take minutes under valgrind). */
  for (size_t cut = 1; cut < len; cut = cut < 64 ? cut + 1 : cut + 7919) {
    emo_status want = cut < 14 ? EMO_STATUS_TRUNCATED : EMO_STATUS_CHECKSUM;
    expect_load(good, cut, want, "truncated");
  }
  expect_load(good, len - 1, EMO_STATUS_CHECKSUM, "one byte short");
  /* Garbage: bytes that are not the magic. */
  for (size_t i = 0; i < 1024; i++) copy[i] = (unsigned char)(i * 7919u >> 3);
  expect_load(copy, 1024, EMO_STATUS_BAD_MAGIC, "garbage");
  /* One flipped bit in the body, in the checksum itself. */
  memcpy(copy, good, len);
  copy[len / 2] ^= 0x10;
  expect_load(copy, len, EMO_STATUS_CHECKSUM, "flipped body bit");
  memcpy(copy, good, len);
  copy[len - 1] ^= 0x01;
  expect_load(copy, len, EMO_STATUS_CHECKSUM, "flipped checksum bit");
  /* A format version this library does not read, 3 (checked before the checksum). */
  memcpy(copy, good, len);
  copy[8] = 3;
  expect_load(copy, len, EMO_STATUS_UNSUPPORTED_VERSION, "version 3");
  /* An f32 file relabelled version 2 (bf16 weights), resealed: refused by its weights' size. */
  memcpy(copy, good, len);
  copy[8] = 2;
  reseal(copy, len);
  expect_load(copy, len, EMO_STATUS_INVALID_MODEL, "f32 weights labelled version 2");
  /* Garbage under a valid magic, version and checksum. */
  memcpy(copy, good, 10);
  for (size_t i = 10; i < 200; i++) copy[i] = 0xFF;
  reseal(copy, 204);
  expect_load(copy, 204, EMO_STATUS_MALFORMED, "garbage body");
  /* Bytes after a valid body. */
  memcpy(copy, good, len - 4);
  memset(copy + len - 4, 0, 8);
  reseal(copy, len + 4);
  expect_load(copy, len + 4, EMO_STATUS_MALFORMED, "trailing bytes");
  EXPECT_DETAIL("after");
  free(copy);
  /* Files that decode but are not valid models, and paths that are not files. */
  static char untouched_storage;
  emo_model *const untouched = (emo_model *)(void *)&untouched_storage;
  emo_model *m = untouched;
  EXPECT(emo_model_load_file(fixture_path(path, sizeof path, dir, "invalid.emo"), &m), EMO_STATUS_INVALID_MODEL);
  EXPECT_DETAIL("lambda");
  EXPECT(emo_model_load_file(fixture_path(path, sizeof path, dir, "toolarge.emo"), &m), EMO_STATUS_TOO_LARGE);
  EXPECT(emo_model_load_file(fixture_path(path, sizeof path, dir, "no-such-file.emo"), &m), EMO_STATUS_IO);
  EXPECT_DETAIL("no-such-file.emo");
  EXPECT(emo_model_load_file(dir, &m), EMO_STATUS_IO);
  EXPECT(emo_model_load_file(fixture_path(path, sizeof path, dir, "cases.txt"), &m), EMO_STATUS_BAD_MAGIC);
  /* Longer than the largest valid file: refused from its size, unread (sparse: one byte written
   * at offset EMO_MAX_FILE_LEN), and a device that never ends, refused once the read passes it. */
  FILE *f = fopen(fixture_path(path, sizeof path, dir, "toolong.emo"), "wb");
  CHECK(f && fseek(f, EMO_MAX_FILE_LEN, SEEK_SET) == 0 && fputc(0, f) == 0 && fclose(f) == 0, "cannot write %s", path);
  EXPECT(emo_model_load_file(path, &m), EMO_STATUS_TOO_LARGE);
  EXPECT_DETAIL("EMO_MAX_FILE_LEN");
  EXPECT_DETAIL("toolong.emo");
  remove(path);
  FILE *zero = fopen("/dev/zero", "rb");
  if (zero) {
    fclose(zero);
    EXPECT(emo_model_load_file("/dev/zero", &m), EMO_STATUS_TOO_LARGE);
    EXPECT_DETAIL("read stopped");
  }
  CHECK(m == untouched, "a failed load wrote its handle");
}

static void status_messages(void) {
  const char *seen[17];
  for (int code = 0; code < 17; code++) {
    seen[code] = emo_status_message(code);
    CHECK(seen[code] && strlen(seen[code]) > 0 && strstr(seen[code], "unknown") == NULL, "message of %d", code);
    for (int other = 0; other < code; other++)
      CHECK(strcmp(seen[code], seen[other]) != 0, "codes %d and %d share a message", code, other);
  }
  const int unknown[] = {-1, 17, 1000, INT32_MIN};
  for (size_t i = 0; i < 4; i++)
    CHECK(strstr(emo_status_message(unknown[i]), "unknown") != NULL, "message of unknown code %d", unknown[i]);
}

int main(int argc, char **argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s FIXTURE_DIR\n", argv[0]);
    return 2;
  }
  char path[4096], no_policy_path[4096], act_overflow_path[4096];
  fixture_path(path, sizeof path, argv[1], "model.emo");
  fixture_path(no_policy_path, sizeof no_policy_path, argv[1], "nopolicy.emo");
  fixture_path(act_overflow_path, sizeof act_overflow_path, argv[1], "actoverflow.emo");
  size_t len = 0;
  unsigned char *bytes = read_bytes(path, &len);
  emo_model *m = NULL, *no_policy = NULL, *act_overflow = NULL;
  if (!bytes || emo_model_load(bytes, len, &m) != EMO_STATUS_OK ||
      emo_model_load_file(no_policy_path, &no_policy) != EMO_STATUS_OK ||
      emo_model_load_file(act_overflow_path, &act_overflow) != EMO_STATUS_OK) {
    fprintf(stderr, "misuse.c: cannot load the fixture in %s: %s\n", argv[1], emo_last_error());
    return 2;
  }
  status_messages();
  null_arguments(m, path, bytes, len);
  wrong_lengths(m);
  overlapping(m);
  non_finite(m, no_policy, act_overflow);
  bad_files(argv[1], bytes, len);
  emo_model_free(m);
  emo_model_free(no_policy);
  emo_model_free(act_overflow);
  free(bytes);
  if (emo_test_failures) {
    fprintf(stderr, "misuse.c: %d checks failed\n", emo_test_failures);
    return 1;
  }
  printf("misuse.c: every misuse got its status code, message and detail; nothing written, nothing crashed\n");
  return 0;
}
