/* Field access to mjModel and mjData for emo-env's Rust bindings, and a quieter warning handler.
 *
 * The MuJoCo functions themselves are declared directly in Rust (they take opaque pointers); only
 * struct fields need the C compiler, which reads their offsets from the headers shipped with the
 * library. The pointers stay valid for the life of the mjData (MuJoCo allocates them once in
 * mj_makeData), so Rust fetches them once. */
#include <stdio.h>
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

void emo_mj_install_warning_handler(void) { mju_user_warning = emo_mj_warning; }
