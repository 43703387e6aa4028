/* Field access to mjModel and mjData for emo-env's Rust bindings, and a quieter warning handler.
 *
 * The MuJoCo functions themselves are declared directly in Rust (they take opaque pointers); only
 * struct fields need the C compiler, which reads their offsets from the headers shipped with the
 * library. The pointers stay valid for the life of the mjData (MuJoCo allocates them once in
 * mj_makeData), so Rust fetches them once. */
#include <setjmp.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

typedef struct {
  int nq, nv, nu, na;
  double timestep;
  mjtNum* qpos;
  mjtNum* qvel;
  mjtNum* ctrl;
  const mjtNum* ctrlrange; /* nu x 2, row-major: low, high */
} emo_mj_layout;

void emo_mj_layout_of(const mjModel* m, mjData* d, emo_mj_layout* out) {
  out->nq = m->nq;
  out->nv = m->nv;
  out->nu = m->nu;
  out->na = m->na;
  out->timestep = m->opt.timestep;
  out->qpos = d->qpos;
  out->qvel = d->qvel;
  out->ctrl = d->ctrl;
  out->ctrlrange = m->actuator_ctrlrange;
}

/* The version of the headers the shim was compiled against, to compare with mj_version(). */
int emo_mj_header_version(void) { return mjVERSION_HEADER; }

/* MuJoCo's default warning handler prints to stdout and appends to MUJOCO_LOG.TXT in the current
 * folder, littering every folder a test or a training run starts in. This one writes to stderr
 * instead, and drops the one warning every load of Gymnasium's half_cheetah.xml gives (its
 * `settotalmass` attribute is deprecated; harmless, and the file is Gymnasium's to change). */
static void emo_mj_warning(const char* msg) {
  if (strstr(msg, "'settotalmass' is deprecated") != NULL) return;
  fprintf(stderr, "MuJoCo warning: %s\n", msg);
}

/* MuJoCo's default error handler prints and calls exit(): a fatal error in one simulation (a
 * model whose stack is too small for a step, an allocation that fails) would end the whole host
 * process, a training run included. Here the engine calls that can raise one run under a
 * setjmp guard, and the error handler jumps back to it with the message, so the call returns an
 * error instead. Only C engine code lies between the guard and the handler (no C++ frames to
 * unwind), and the mjData is reset before it is used again (`mj_resetData` also resets the
 * stack the failed call left). Outside a guarded call (another library's use of MuJoCo in the
 * same process) the handler keeps MuJoCo's own behaviour: print and exit. */
static _Thread_local jmp_buf* emo_mj_guard = NULL;
static _Thread_local char emo_mj_error_text[1024];

static void emo_mj_error(const char* msg) {
  snprintf(emo_mj_error_text, sizeof emo_mj_error_text, "%s", msg);
  if (emo_mj_guard != NULL) longjmp(*emo_mj_guard, 1);
  fprintf(stderr, "MuJoCo error: %s\n", msg);
  exit(EXIT_FAILURE);
}

void emo_mj_install_warning_handler(void) {
  mju_user_warning = emo_mj_warning;
  mju_user_error = emo_mj_error;
}

/* The message of the last fatal error on this thread. */
const char* emo_mj_last_error(void) { return emo_mj_error_text; }

/* Runs `body` under the guard: 0 when it returned, 1 when MuJoCo raised a fatal error. */
#define EMO_GUARDED(body)                 \
  do {                                    \
    jmp_buf env;                          \
    jmp_buf* volatile outer = emo_mj_guard; \
    if (setjmp(env) != 0) {               \
      emo_mj_guard = outer;               \
      return 1;                           \
    }                                     \
    emo_mj_guard = &env;                  \
    body;                                 \
    emo_mj_guard = outer;                 \
    return 0;                             \
  } while (0)

int emo_mj_step(const mjModel* m, mjData* d, int n) {
  EMO_GUARDED({
    for (int i = 0; i < n; i++) mj_step(m, d);
    mj_rnePostConstraint(m, d);
  });
}

int emo_mj_forward(const mjModel* m, mjData* d) { EMO_GUARDED(mj_forward(m, d)); }

int emo_mj_reset(const mjModel* m, mjData* d) { EMO_GUARDED(mj_resetData(m, d)); }

/* mj_makeData under the guard: NULL where it failed (the message in emo_mj_last_error). */
mjData* emo_mj_make_data(const mjModel* m) {
  mjData* volatile d = NULL;
  jmp_buf env;
  jmp_buf* volatile outer = emo_mj_guard;
  if (setjmp(env) != 0) {
    emo_mj_guard = outer;
    return NULL;
  }
  emo_mj_guard = &env;
  d = mj_makeData(m);
  emo_mj_guard = outer;
  if (d == NULL) snprintf(emo_mj_error_text, sizeof emo_mj_error_text, "mj_makeData returned NULL");
  return d;
}
