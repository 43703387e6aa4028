/*
 * Shared by the C and C++ tests of tests/c: reading the fixture that
 * `cargo run -p emo-ffi --example fixture -- DIR` writes (the answers of the Rust API for
 * model.emo), reading files, and the CHECK macro. Everything is static inline so that a program
 * that uses part of it compiles warning-free under -Wall -Wextra -Werror.
 */
#ifndef EMO_TESTS_FIXTURE_H
#define EMO_TESTS_FIXTURE_H

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "emo.h"

/* Failed checks so far; a program exits non-zero when any failed. */
static int emo_test_failures;

#define CHECK(cond, ...)                                                              \
  do {                                                                                \
    if (!(cond)) {                                                                    \
      fprintf(stderr, "%s:%d: check failed: %s: ", __FILE__, __LINE__, #cond);         \
      fprintf(stderr, __VA_ARGS__);                                                   \
      fputc('\n', stderr);                                                            \
      emo_test_failures++;                                                            \
    }                                                                                 \
  } while (0)

/* The fixture: n cases, each array flat (row after row). */
typedef struct {
  size_t obs_dim, act_dim, out_dim, n;
  float *obs, *act, *next_obs, *variance, *action;
  emo_step *steps;
} fixture;

static inline void fixture_die(const char *what, const char *path) {
  fprintf(stderr, "fixture: %s: %s\n", what, path);
  exit(2);
}

/* `n` floats written as the hexadecimal bits of each f32: exact. */
static inline void read_hex_floats(FILE *f, float *out, size_t n, const char *path) {
  for (size_t i = 0; i < n; i++) {
    unsigned int bits;
    if (fscanf(f, "%x", &bits) != 1) fixture_die("short or bad cases file", path);
    uint32_t word = (uint32_t)bits;
    memcpy(&out[i], &word, sizeof word);
  }
}

static inline void *fixture_alloc(size_t n, size_t size) {
  void *p = calloc(n ? n : 1, size);
  if (!p) fixture_die("out of memory", "");
  return p;
}

/* `dir/name` into `buf`. */
static inline const char *fixture_path(char *buf, size_t len, const char *dir, const char *name) {
  snprintf(buf, len, "%s/%s", dir, name);
  return buf;
}

static inline fixture fixture_read(const char *dir) {
  char path[4096];
  fixture_path(path, sizeof path, dir, "cases.txt");
  FILE *f = fopen(path, "r");
  if (!f) fixture_die("cannot open", path);
  fixture fx;
  memset(&fx, 0, sizeof fx);
  int version = 0;
  if (fscanf(f, "emo-fixture %d %zu %zu %zu %zu", &version, &fx.obs_dim, &fx.act_dim, &fx.out_dim, &fx.n) != 5 ||
      version != 1)
    fixture_die("bad header", path);
  fx.obs = (float *)fixture_alloc(fx.n * fx.obs_dim, sizeof(float));
  fx.act = (float *)fixture_alloc(fx.n * fx.act_dim, sizeof(float));
  fx.next_obs = (float *)fixture_alloc(fx.n * fx.obs_dim, sizeof(float));
  fx.variance = (float *)fixture_alloc(fx.n * fx.out_dim, sizeof(float));
  fx.action = (float *)fixture_alloc(fx.n * fx.act_dim, sizeof(float));
  fx.steps = (emo_step *)fixture_alloc(fx.n, sizeof(emo_step));
  for (size_t i = 0; i < fx.n; i++) {
    read_hex_floats(f, fx.obs + i * fx.obs_dim, fx.obs_dim, path);
    read_hex_floats(f, fx.act + i * fx.act_dim, fx.act_dim, path);
    read_hex_floats(f, fx.next_obs + i * fx.obs_dim, fx.obs_dim, path);
    read_hex_floats(f, fx.variance + i * fx.out_dim, fx.out_dim, path);
    float rup[3];
    read_hex_floats(f, rup, 3, path);
    int done = 0;
    if (fscanf(f, "%d", &done) != 1) fixture_die("bad done flag", path);
    fx.steps[i].reward = rup[0];
    fx.steps[i].uncertainty = rup[1];
    fx.steps[i].penalised_reward = rup[2];
    fx.steps[i].done = done != 0;
    read_hex_floats(f, fx.action + i * fx.act_dim, fx.act_dim, path);
  }
  fclose(f);
  return fx;
}

static inline void fixture_free(fixture *fx) {
  free(fx->obs);
  free(fx->act);
  free(fx->next_obs);
  free(fx->variance);
  free(fx->action);
  free(fx->steps);
}

/* The whole file at `path` (malloc'd; *len its size), or NULL. */
static inline unsigned char *read_bytes(const char *path, size_t *len) {
  FILE *f = fopen(path, "rb");
  if (!f) return NULL;
  fseek(f, 0, SEEK_END);
  long size = ftell(f);
  fseek(f, 0, SEEK_SET);
  unsigned char *buf = (unsigned char *)fixture_alloc(size > 0 ? (size_t)size : 1, 1);
  *len = fread(buf, 1, (size_t)size, f);
  fclose(f);
  return buf;
}

/* The same kernel runs on both sides, so the answers should be identical; 1e-6 relative (with
 * a floor of 1e-6 absolute) leaves room for nothing but rounding. */
static inline int close_enough(float got, float want) {
  return got == want || fabsf(got - want) <= 1e-6f * fmaxf(1.0f, fabsf(want));
}

/* Checks `n` floats against the expected ones; `what` names them in the failure message. */
static inline void check_floats(const float *got, const float *want, size_t n, const char *what, size_t row) {
  for (size_t i = 0; i < n; i++)
    CHECK(close_enough(got[i], want[i]), "%s[%zu] of case %zu: got %.9g, want %.9g", what, i, row, (double)got[i],
          (double)want[i]);
}

static inline void check_step(const emo_step *got, const emo_step *want, size_t row) {
  check_floats(&got->reward, &want->reward, 1, "reward", row);
  check_floats(&got->uncertainty, &want->uncertainty, 1, "uncertainty", row);
  check_floats(&got->penalised_reward, &want->penalised_reward, 1, "penalised_reward", row);
  CHECK(got->done == want->done, "done of case %zu: got %d, want %d", row, got->done, want->done);
}

#endif /* EMO_TESTS_FIXTURE_H */
