/* Field access to mjModel and mjData for emo-env's Rust bindings.
 *
 * The MuJoCo functions themselves are declared directly in Rust (they take opaque pointers); only
 * struct fields need the C compiler, which reads their offsets from the headers shipped with the
 * library. The pointers stay valid for the life of the mjData (MuJoCo allocates them once in
 * mj_makeData), so Rust fetches them once. */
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
