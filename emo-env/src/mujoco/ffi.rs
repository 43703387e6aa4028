//! The raw MuJoCo 3.17.0 C API that the environments use, and the shim's field accessors
//! (`csrc/shim.c`). Only what is needed: load, version and cleanup directly; make data, reset,
//! forward, step and the post-step force pass Gymnasium runs through the shim's guarded
//! wrappers, so a fatal MuJoCo error returns instead of exiting. Everything here is `unsafe` to call; `sim.rs`
//! is the only caller and the place where the safety arguments are made.

use std::ffi::{c_char, c_int, c_void};

/// `mjModel`, opaque: fields are read through the shim.
#[repr(C)]
pub struct MjModel {
    _opaque: [u8; 0],
}

/// `mjData`, opaque: fields are read through the shim.
#[repr(C)]
pub struct MjData {
    _opaque: [u8; 0],
}

/// `emo_mj_layout` of `csrc/shim.c`: sizes and the data arrays, fetched once per `mjData`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub nq: c_int,
    pub nv: c_int,
    pub nu: c_int,
    pub na: c_int,
    pub timestep: f64,
    pub qpos: *mut f64,
    pub qvel: *mut f64,
    pub ctrl: *mut f64,
    /// `nu x 2`, row-major (low, high).
    pub ctrlrange: *const f64,
}

impl Layout {
    pub const EMPTY: Layout = Layout {
        nq: 0,
        nv: 0,
        nu: 0,
        na: 0,
        timestep: 0.0,
        qpos: std::ptr::null_mut(),
        qvel: std::ptr::null_mut(),
        ctrl: std::ptr::null_mut(),
        ctrlrange: std::ptr::null(),
    };
}

extern "C" {
    pub fn mj_loadXML(
        filename: *const c_char,
        vfs: *const c_void,
        error: *mut c_char,
        error_sz: c_int,
    ) -> *mut MjModel;
    pub fn mj_deleteModel(m: *mut MjModel);
    pub fn mj_deleteData(d: *mut MjData);
    pub fn mj_version() -> c_int;

    pub fn emo_mj_layout_of(m: *const MjModel, d: *mut MjData, out: *mut Layout);
    pub fn emo_mj_header_version() -> c_int;
    pub fn emo_mj_install_warning_handler();
    /// `n` x `mj_step` then `mj_rnePostConstraint` under the shim's error guard: 0, or 1 on
    /// a fatal MuJoCo error (then [`emo_mj_last_error`] says which).
    pub fn emo_mj_step(m: *const MjModel, d: *mut MjData, n: c_int) -> c_int;
    /// `mj_forward` under the guard.
    pub fn emo_mj_forward(m: *const MjModel, d: *mut MjData) -> c_int;
    /// `mj_resetData` under the guard.
    pub fn emo_mj_reset(m: *const MjModel, d: *mut MjData) -> c_int;
    /// `mj_makeData` under the guard; null on failure.
    pub fn emo_mj_make_data(m: *const MjModel) -> *mut MjData;
    /// This thread's last fatal MuJoCo error message (NUL-terminated, owned by the shim).
    pub fn emo_mj_last_error() -> *const c_char;
}
