//! The parts of LAMMPS's C library interface (`library.h`, built with
//! `LAMMPS_SMALLBIG`: 32-bit atom ids, 64-bit step counts) that the back end
//! uses, and a safe handle around one LAMMPS instance.
//!
//! Every command goes through [`Lammps::command`], which turns a LAMMPS error
//! into our error when the library was built with exceptions and otherwise
//! relies on the caller having checked its input (LAMMPS then aborts).

use crate::error::{Error, Result};
use std::ffi::{c_char, c_double, c_int, c_void, CString};

#[link(name = "lammps")]
extern "C" {
    fn lammps_open_no_mpi(
        argc: c_int,
        argv: *mut *mut c_char,
        ptr: *mut *mut c_void,
    ) -> *mut c_void;
    fn lammps_close(handle: *mut c_void);
    fn lammps_mpi_finalize();
    fn lammps_command(handle: *mut c_void, cmd: *const c_char) -> *mut c_char;
    fn lammps_extract_setting(handle: *mut c_void, keyword: *const c_char) -> c_int;
    fn lammps_extract_atom(handle: *mut c_void, name: *const c_char) -> *mut c_void;
    fn lammps_get_natoms(handle: *mut c_void) -> c_double;
    fn lammps_gather_atoms_concat(
        handle: *mut c_void,
        name: *const c_char,
        kind: c_int,
        count: c_int,
        data: *mut c_void,
    );
    fn lammps_create_atoms(
        handle: *mut c_void,
        n: c_int,
        id: *const c_int,
        kind: *const c_int,
        x: *const c_double,
        v: *const c_double,
        image: *const c_int,
        bexpand: c_int,
    ) -> c_int;
    fn lammps_fix_external_get_force(handle: *mut c_void, id: *const c_char) -> *mut *mut c_double;
    fn lammps_set_fix_external_callback(
        handle: *mut c_void,
        id: *const c_char,
        callback: Trampoline,
        ptr: *mut c_void,
    );
    fn lammps_config_has_exceptions() -> c_int;
    fn lammps_has_error(handle: *mut c_void) -> c_int;
    fn lammps_get_last_error_message(
        handle: *mut c_void,
        buffer: *mut c_char,
        size: c_int,
    ) -> c_int;
    fn lammps_version(handle: *mut c_void) -> c_int;
}

fn cstring(s: &str) -> CString {
    // Our commands and names never hold NUL bytes; one would be a bug here.
    CString::new(s).expect("a LAMMPS command without NUL bytes")
}

/// fix external's callback (LAMMPS_SMALLBIG): (ptr, timestep, nlocal, ids,
/// x, fexternal).
type Trampoline =
    extern "C" fn(*mut c_void, i64, c_int, *mut c_int, *mut *mut c_double, *mut *mut c_double);

/// This rank's own atoms as a callback sees them.
pub struct LocalAtoms<'a> {
    pub types: &'a [c_int],
    pub x: &'a [[f64; 3]],
    pub v: &'a [[f64; 3]],
    pub radius: &'a [f64],
    pub rmass: &'a [f64],
}

/// Forces that depend on the state at every step: the callback writes one
/// force per local atom.
pub type StepForce = Box<dyn FnMut(&LocalAtoms, &mut [[f64; 3]])>;

struct CallbackData {
    handle: *mut c_void,
    force: StepForce,
}

extern "C" fn trampoline(
    ptr: *mut c_void,
    _step: i64,
    nlocal: c_int,
    _ids: *mut c_int,
    x: *mut *mut c_double,
    fext: *mut *mut c_double,
) {
    let n = nlocal.max(0) as usize;
    if n == 0 || ptr.is_null() {
        return;
    }
    // SAFETY: ptr is the CallbackData registered with this instance, alive
    // until the instance is closed. LAMMPS's per-atom 2-d arrays are one
    // contiguous block (memory->create), so row 0 starts n rows of three;
    // "type", "v", "radius" and "rmass" exist for atom_style sphere.
    unsafe {
        let data = &mut *(ptr as *mut CallbackData);
        let get = |name: &str| {
            let c = cstring(name);
            lammps_extract_atom(data.handle, c.as_ptr())
        };
        let rows = |p: *mut *mut c_double| std::slice::from_raw_parts(*p as *const [f64; 3], n);
        let types = std::slice::from_raw_parts(get("type") as *const c_int, n);
        let v = rows(get("v") as *mut *mut c_double);
        let radius = std::slice::from_raw_parts(get("radius") as *const f64, n);
        let rmass = std::slice::from_raw_parts(get("rmass") as *const f64, n);
        let atoms = LocalAtoms {
            types,
            x: rows(x),
            v,
            radius,
            rmass,
        };
        let out = std::slice::from_raw_parts_mut(*fext as *mut [f64; 3], n);
        // A panic must not unwind into C++.
        if std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (data.force)(&atoms, out)))
            .is_err()
        {
            std::process::abort();
        }
    }
}

/// One LAMMPS instance on MPI_COMM_WORLD (MPI is initialised by the first).
pub struct Lammps {
    handle: *mut c_void,
    /// Freed after the instance is closed (see `Drop`); LAMMPS holds their
    /// addresses, so they are raw heap pointers that never move.
    callbacks: Vec<*mut CallbackData>,
}

impl Lammps {
    /// A silent instance: no log file, no screen output, no citation note;
    /// with SEEPAGE_LAMMPS_SCREEN set, LAMMPS writes its screen output (and
    /// the message of an error it aborts on) to stdout.
    pub fn open() -> Result<Lammps> {
        let args: &[&str] = if std::env::var_os("SEEPAGE_LAMMPS_SCREEN").is_some() {
            &["seepage", "-log", "none", "-nocite"]
        } else {
            &["seepage", "-log", "none", "-screen", "none", "-nocite"]
        };
        let owned: Vec<CString> = args.iter().map(|a| cstring(a)).collect();
        let mut argv: Vec<*mut c_char> = owned.iter().map(|a| a.as_ptr() as *mut c_char).collect();
        // SAFETY: argv points at NUL-terminated strings that outlive the call;
        // LAMMPS copies what it keeps.
        let handle = unsafe {
            lammps_open_no_mpi(argv.len() as c_int, argv.as_mut_ptr(), std::ptr::null_mut())
        };
        if handle.is_null() {
            return Err(Error::Particles("LAMMPS could not be created".into()));
        }
        let lmp = Lammps {
            handle,
            callbacks: Vec::new(),
        };
        // The declarations above are LAMMPS_SMALLBIG's: 32-bit atom ids and
        // image flags, 64-bit step counts.
        let sizes = [
            ("tagint", lmp.setting("tagint"), 4),
            ("imageint", lmp.setting("imageint"), 4),
            ("bigint", lmp.setting("bigint"), 8),
        ];
        if let Some((name, got, want)) = sizes.iter().find(|(_, got, want)| got != want) {
            return Err(Error::Particles(format!(
                "this liblammps has a {got}-byte {name}, seepage is built for {want} bytes (LAMMPS_SMALLBIG, as Debian's)"
            )));
        }
        Ok(lmp)
    }

    /// Whether LAMMPS reports errors to the caller (else it aborts on one).
    pub fn has_exceptions() -> bool {
        // SAFETY: a query without arguments.
        unsafe { lammps_config_has_exceptions() != 0 }
    }

    /// The library's version as a date number (20210929 for 29 Sep 2021).
    pub fn version(&self) -> i32 {
        // SAFETY: a live handle.
        unsafe { lammps_version(self.handle) }
    }

    /// Runs one input-script command.
    pub fn command(&self, cmd: &str) -> Result<()> {
        let c = cstring(cmd);
        // SAFETY: a live handle and a NUL-terminated command.
        unsafe { lammps_command(self.handle, c.as_ptr()) };
        self.check(cmd)
    }

    fn check(&self, what: &str) -> Result<()> {
        // SAFETY: a live handle; the buffer is large enough and LAMMPS
        // NUL-terminates what it writes.
        unsafe {
            if lammps_has_error(self.handle) == 0 {
                return Ok(());
            }
            let mut buf = vec![0 as c_char; 2048];
            lammps_get_last_error_message(self.handle, buf.as_mut_ptr(), buf.len() as c_int);
            let msg = std::ffi::CStr::from_ptr(buf.as_ptr()).to_string_lossy();
            Err(Error::Particles(format!(
                "LAMMPS refused `{what}`: {}",
                msg.trim()
            )))
        }
    }

    /// An integer setting: "world_rank", "world_size", "nlocal", ...
    pub fn setting(&self, name: &str) -> i32 {
        let c = cstring(name);
        // SAFETY: a live handle and a NUL-terminated name.
        unsafe { lammps_extract_setting(self.handle, c.as_ptr()) }
    }

    /// The total number of atoms on all ranks.
    pub fn natoms(&self) -> u64 {
        // SAFETY: a live handle.
        unsafe { lammps_get_natoms(self.handle) as u64 }
    }

    /// Creates atoms (LAMMPS ids, 1-based types, positions and velocities as
    /// flat xyz triples); each rank keeps those in its sub-domain, `bexpand`
    /// lets a shrink-wrapped box grow to hold them.
    pub fn create_atoms(&self, ids: &[i32], types: &[i32], x: &[f64], v: &[f64]) -> Result<()> {
        let n = ids.len();
        assert!(types.len() == n && x.len() == 3 * n && v.len() == 3 * n);
        // SAFETY: all arrays have the lengths LAMMPS reads (n, n, 3n, 3n).
        unsafe {
            lammps_create_atoms(
                self.handle,
                n as c_int,
                ids.as_ptr(),
                types.as_ptr(),
                x.as_ptr(),
                v.as_ptr(),
                std::ptr::null(),
                1,
            );
        }
        self.check("create_atoms (library)")
    }

    /// A per-atom double property of all atoms on all ranks, concatenated in
    /// rank order (`count` values per atom).
    pub fn gather_f64(&self, name: &str, count: usize) -> Vec<f64> {
        self.gather(name, 1, count)
    }

    /// A per-atom integer property, in the order of `gather_f64`.
    pub fn gather_i32(&self, name: &str, count: usize) -> Vec<i32> {
        self.gather(name, 0, count)
    }

    /// `lammps_gather_atoms_concat` of a property LAMMPS stores as `T`
    /// (`kind` 1 for double, 0 for int).
    fn gather<T: Copy + Default>(&self, name: &str, kind: c_int, count: usize) -> Vec<T> {
        let n = self.natoms() as usize;
        let mut out = vec![T::default(); n * count];
        let c = cstring(name);
        // SAFETY: `out` holds natoms * count values of the type `kind` names,
        // as LAMMPS writes.
        unsafe {
            lammps_gather_atoms_concat(
                self.handle,
                c.as_ptr(),
                kind,
                count as c_int,
                out.as_mut_ptr() as *mut c_void,
            )
        };
        out
    }

    /// The ids of this rank's own atoms, in local order.
    pub fn local_ids(&self) -> Vec<i32> {
        let n = self.setting("nlocal").max(0) as usize;
        let c = cstring("id");
        // SAFETY: "id" is an int array with at least nlocal entries.
        unsafe {
            let p = lammps_extract_atom(self.handle, c.as_ptr()) as *const c_int;
            if p.is_null() || n == 0 {
                return Vec::new();
            }
            std::slice::from_raw_parts(p, n).to_vec()
        }
    }

    /// Writes a per-atom double (one value per atom: "radius", "rmass") of
    /// this rank's own atoms, `value(local index)`.
    pub fn set_local_f64(&self, name: &str, value: impl Fn(usize) -> f64) {
        let n = self.setting("nlocal").max(0) as usize;
        let c = cstring(name);
        // SAFETY: the named property is a double array with at least nlocal
        // entries for atom_style sphere.
        unsafe {
            let p = lammps_extract_atom(self.handle, c.as_ptr()) as *mut c_double;
            if p.is_null() {
                return;
            }
            for (i, v) in std::slice::from_raw_parts_mut(p, n).iter_mut().enumerate() {
                *v = value(i);
            }
        }
    }

    /// Sets fix external's force on this rank's own atoms (pf/array mode),
    /// `force(local index)`.
    pub fn set_external_forces(&self, fix: &str, force: impl Fn(usize) -> [f64; 3]) -> Result<()> {
        let n = self.setting("nlocal").max(0) as usize;
        let c = cstring(fix);
        // SAFETY: fix external's array holds nlocal rows of three doubles.
        unsafe {
            let rows = lammps_fix_external_get_force(self.handle, c.as_ptr());
            self.check("fix external (get force)")?;
            if rows.is_null() {
                return if n == 0 {
                    Ok(())
                } else {
                    Err(Error::Particles(format!(
                        "LAMMPS has no fix external `{fix}`"
                    )))
                };
            }
            for i in 0..n {
                let row = std::slice::from_raw_parts_mut(*rows.add(i), 3);
                row.copy_from_slice(&force(i));
            }
        }
        Ok(())
    }

    /// Makes `force` fix external `fix`'s callback (pf/callback mode): called
    /// at setup and at every step with this rank's own atoms.
    pub fn set_step_force(&mut self, fix: &str, force: StepForce) -> Result<()> {
        let data = Box::into_raw(Box::new(CallbackData {
            handle: self.handle,
            force,
        }));
        self.callbacks.push(data);
        let c = cstring(fix);
        // SAFETY: the data stays at its address until the instance is
        // closed; it is freed after lammps_close.
        unsafe {
            lammps_set_fix_external_callback(
                self.handle,
                c.as_ptr(),
                trampoline,
                data as *mut c_void,
            )
        };
        self.check("fix external (set callback)")
    }
}

impl Drop for Lammps {
    fn drop(&mut self) {
        // SAFETY: the handle is live and closed once; then no callback can
        // run, and each data pointer came from Box::into_raw.
        unsafe {
            lammps_close(self.handle);
            for &d in &self.callbacks {
                drop(Box::from_raw(d));
            }
        }
    }
}

/// Ends MPI for the process; call once, after the last instance is closed.
pub fn finalize_mpi() {
    // SAFETY: a library call without arguments; LAMMPS checks MPI's state.
    unsafe { lammps_mpi_finalize() }
}
