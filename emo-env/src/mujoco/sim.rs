//! A safe owner of one MuJoCo model and its data: load an MJCF file, read and write qpos, qvel and
//! ctrl as slices, reset, forward, step. The tasks are written against this, never against `ffi`.

use std::ffi::{c_char, CStr, CString};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Once;

use super::ffi::{self, Layout, MjData, MjModel};
use crate::EnvError;

/// One model and one data, owned; freed on drop.
#[derive(Debug)]
pub struct Sim {
    model: NonNull<MjModel>,
    data: NonNull<MjData>,
    layout: Layout,
}

// SAFETY: the Sim owns its model and data exclusively (nothing else holds the pointers), and
// MuJoCo keeps no thread-local state tied to them, so moving a Sim to another thread is sound.
// It is not Sync: `&Sim` exposes no mutation, but there is no need to share one either.
unsafe impl Send for Sim {}

/// `mj_version()` encodes 3.17.0 as 3017000, as `mjVERSION_HEADER` does.
pub fn library_version() -> i32 {
    // SAFETY: a pure function of the loaded library with no arguments.
    unsafe { ffi::mj_version() }
}

impl Sim {
    /// Loads an MJCF file and makes its data. Refuses a libmujoco other than the headers' version:
    /// MuJoCo promises no ABI across versions, and the shim's field offsets come from the headers.
    pub fn load(path: &Path) -> Result<Self, EnvError> {
        // SAFETY: both are argument-free queries.
        let (expected, found) = unsafe { (ffi::emo_mj_header_version(), ffi::mj_version()) };
        if expected != found {
            return Err(EnvError::Version { expected, found });
        }
        static QUIET: Once = Once::new();
        // SAFETY: sets MuJoCo's global warning hook to a C function that lives as long as the
        // program; Once makes it a single write, before any model of this crate exists.
        QUIET.call_once(|| unsafe { ffi::emo_mj_install_warning_handler() });
        let shown = path.display().to_string();
        let load_error = |message: String| EnvError::Load { path: shown.clone(), message };
        let c_path = CString::new(path.as_os_str().as_encoded_bytes())
            .map_err(|_| load_error("the path contains a NUL byte".into()))?;
        let mut message = [0 as c_char; 1024];
        // SAFETY: c_path is NUL-terminated; a null VFS means "read from the file system"; the
        // error buffer is writable for the length passed (MuJoCo NUL-terminates within it).
        let model = unsafe {
            ffi::mj_loadXML(
                c_path.as_ptr(),
                std::ptr::null(),
                message.as_mut_ptr(),
                message.len() as i32,
            )
        };
        let Some(model) = NonNull::new(model) else {
            // SAFETY: MuJoCo wrote a NUL-terminated string into the buffer, which was zeroed
            // first, so a terminator exists even if it wrote nothing.
            let text = unsafe { CStr::from_ptr(message.as_ptr()) };
            return Err(load_error(text.to_string_lossy().into_owned()));
        };
        // SAFETY: model is a valid model just returned by mj_loadXML.
        let data = unsafe { ffi::emo_mj_make_data(model.as_ptr()) };
        let Some(data) = NonNull::new(data) else {
            // SAFETY: model is valid and owned here; nothing else refers to it.
            unsafe { ffi::mj_deleteModel(model.as_ptr()) };
            return Err(load_error("mj_makeData failed (out of memory?)".into()));
        };
        let mut layout = Layout::EMPTY;
        // SAFETY: model and data are valid and belong together; layout is a writable out-param.
        unsafe { ffi::emo_mj_layout_of(model.as_ptr(), data.as_ptr(), &mut layout) };
        Ok(Self { model, data, layout })
    }

    pub fn nq(&self) -> usize {
        self.layout.nq.max(0) as usize
    }
    pub fn nv(&self) -> usize {
        self.layout.nv.max(0) as usize
    }
    pub fn nu(&self) -> usize {
        self.layout.nu.max(0) as usize
    }
    /// Seconds per `mj_step` (`opt.timestep`).
    pub fn timestep(&self) -> f64 {
        self.layout.timestep
    }

    pub fn qpos(&self) -> &[f64] {
        // SAFETY: mj_makeData allocated qpos with nq values for the life of data, which self
        // owns; the borrow of self keeps it alive and unaliased by mutation.
        unsafe { std::slice::from_raw_parts(self.layout.qpos, self.nq()) }
    }
    pub fn qvel(&self) -> &[f64] {
        // SAFETY: as for qpos, with nv values.
        unsafe { std::slice::from_raw_parts(self.layout.qvel, self.nv()) }
    }
    pub fn qpos_mut(&mut self) -> &mut [f64] {
        // SAFETY: as for qpos; &mut self makes this the only live reference.
        unsafe { std::slice::from_raw_parts_mut(self.layout.qpos, self.nq()) }
    }
    pub fn qvel_mut(&mut self) -> &mut [f64] {
        // SAFETY: as for qpos_mut, with nv values.
        unsafe { std::slice::from_raw_parts_mut(self.layout.qvel, self.nv()) }
    }
    pub fn ctrl_mut(&mut self) -> &mut [f64] {
        // SAFETY: as for qpos_mut, with nu values.
        unsafe { std::slice::from_raw_parts_mut(self.layout.ctrl, self.nu()) }
    }
    /// `(low, high)` of actuator `i`'s control range.
    pub fn ctrl_range(&self, i: usize) -> Option<(f64, f64)> {
        if i >= self.nu() {
            return None;
        }
        // SAFETY: actuator_ctrlrange holds nu x 2 values in the model, which self owns; i < nu.
        unsafe { Some((*self.layout.ctrlrange.add(2 * i), *self.layout.ctrlrange.add(2 * i + 1))) }
    }

    /// `mj_resetData`: every data field back to the model's defaults (qpos0, zero velocity,
    /// zero warm start, time 0). Also what makes the data usable again after a fatal error.
    pub fn reset_data(&mut self) -> Result<(), EnvError> {
        // SAFETY: model and data are valid, belong together, and &mut self excludes other use.
        let failed = unsafe { ffi::emo_mj_reset(self.model.as_ptr(), self.data.as_ptr()) };
        self.check(failed, "mj_resetData")
    }

    /// `mj_forward`: recompute everything derived from the state without advancing time.
    pub fn forward(&mut self) -> Result<(), EnvError> {
        // SAFETY: as for reset_data.
        let failed = unsafe { ffi::emo_mj_forward(self.model.as_ptr(), self.data.as_ptr()) };
        self.check(failed, "mj_forward")
    }

    /// Gymnasium's `_step_mujoco_simulation`: `n` calls of `mj_step` with the ctrl already set,
    /// then `mj_rnePostConstraint` (the contact and constraint forces that `cfrc_ext` reads;
    /// these tasks' observations do not use them, but the simulator state then matches). A
    /// fatal MuJoCo error is an `EnvError::Simulation`, not the end of the process; the data
    /// must then be reset before the next step.
    pub fn step(&mut self, n: usize) -> Result<(), EnvError> {
        let n = i32::try_from(n).unwrap_or(i32::MAX);
        // SAFETY: as for reset_data.
        let failed = unsafe { ffi::emo_mj_step(self.model.as_ptr(), self.data.as_ptr(), n) };
        self.check(failed, "mj_step")
    }

    /// The error of a guarded call that failed.
    fn check(&self, failed: i32, call: &'static str) -> Result<(), EnvError> {
        if failed == 0 {
            return Ok(());
        }
        // SAFETY: the shim's thread-local buffer, NUL-terminated by snprintf, written by the
        // failed call on this thread.
        let text = unsafe { CStr::from_ptr(ffi::emo_mj_last_error()) };
        Err(EnvError::Simulation { call, message: text.to_string_lossy().into_owned() })
    }
}

impl Drop for Sim {
    fn drop(&mut self) {
        // SAFETY: both were made by MuJoCo in `load`, are owned only by self, and are freed once.
        unsafe {
            ffi::mj_deleteData(self.data.as_ptr());
            ffi::mj_deleteModel(self.model.as_ptr());
        }
    }
}
