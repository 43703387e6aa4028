//! The raw MuJoCo 3.17.0 C API that the environments use, and the shim's field accessors
//! (`csrc/shim.c`). Only what is needed: load, make data, reset, forward, step, the post-step
//! force pass Gymnasium runs, version and cleanup. Everything here is `unsafe` to call; `sim.rs`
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
    pub fn mj_makeData(m: *const MjModel) -> *mut MjData;
    pub fn mj_deleteModel(m: *mut MjModel);
    pub fn mj_deleteData(d: *mut MjData);
    pub fn mj_resetData(m: *const MjModel, d: *mut MjData);
    pub fn mj_forward(m: *const MjModel, d: *mut MjData);
    pub fn mj_step(m: *const MjModel, d: *mut MjData);
    pub fn mj_rnePostConstraint(m: *const MjModel, d: *mut MjData);
    pub fn mj_version() -> c_int;

    pub fn emo_mj_layout_of(m: *const MjModel, d: *mut MjData, out: *mut Layout);
    pub fn emo_mj_header_version() -> c_int;
    pub fn emo_mj_install_warning_handler();
}
