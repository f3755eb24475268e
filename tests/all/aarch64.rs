//! The build a programme installs (`cargo xtask dist`) and the aarch64 binary proven equal:
//!
//! - the glibc floor (2.35, JetPack 6) of the packaged binaries, by the same check the dist
//!   build runs (`xtask/src/glibc.rs`);
//! - the arm64 and amd64 packages hold the same paths, the tarballs the same files as the
//!   packages, the checksums verify;
//! - the amd64 package installed with `dpkg -i`, `rgs validate /etc/rgs/*.yaml` (and
//!   `rgs doctor` where the binary has it) from the installed paths, its conffile kept over a
//!   reinstall, then removed;
//! - the aarch64 `rgs` under `qemu-aarch64` with the aarch64 ONNX Runtime of the pinned wheel
//!   decides as the x86_64 `rgs` on the same profiles and frames (`equality` module).
//!
//! The packages are what `cargo xtask test` builds before the tests (`cargo xtask dist
//! --target aarch64-unknown-linux-gnu` and `--target x86_64-unknown-linux-gnu --profile dev`);
//! without them these tests skip with the command to run.

use crate::common;
#[path = "aarch64/equality.rs"]
mod equality;
#[path = "../../xtask/src/glibc.rs"]
mod glibc;

use common::repo_root;
use common::skip::skip;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const VERSION: &str = env!("CARGO_PKG_VERSION");
const AARCH64: &str = "aarch64-unknown-linux-gnu";
const X86_64: &str = "x86_64-unknown-linux-gnu";

/// The package and tarball of one architecture, as `cargo xtask dist` left them.
#[derive(Debug)]
pub struct Built {
    pub deb: PathBuf,
    pub tarball: PathBuf,
    pub sums: PathBuf,
    /// Built by zigbuild against glibc 2.35 (not the test build packaged with `--profile dev`).
    pub zig: bool,
}

/// The built package of `target`: `dist/` (zigbuild), else `dist/dev/` for x86_64; `None`
/// after the skip line.
pub fn built(target: &str) -> Option<Built> {
    let arch = if target == AARCH64 { "arm64" } else { "amd64" };
    let mut dirs = vec![(repo_root().join("dist"), true)];
    if target == X86_64 {
        dirs.push((repo_root().join("dist").join("dev"), false));
    }
    for (dir, zig) in dirs {
        let deb = dir.join(format!("rgs_{VERSION}_{arch}.deb"));
        let tarball = dir.join(format!("rgs-{VERSION}-{target}.tar.gz"));
        if deb.is_file() && tarball.is_file() {
            let sums = dir.join("SHA256SUMS");
            return Some(Built {
                deb,
                tarball,
                sums,
                zig,
            });
        }
    }
    let profile = if target == AARCH64 {
        ""
    } else {
        " --profile dev"
    };
    skip(format!(
        "no {arch} package under dist/: run `cargo xtask dist --target {target}{profile}` (cargo xtask test does)"
    ));
    None
}

fn ok(o: &Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what} failed ({}): {}{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn run(cmd: &mut Command, what: &str) -> String {
    let o = cmd
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot start: {e}"));
    ok(&o, what)
}

/// `dpkg-deb -x` of a package into a fresh folder.
pub fn extract(deb: &Path, into: &Path) {
    run(
        Command::new("dpkg-deb").arg("-x").arg(deb).arg(into),
        "dpkg-deb -x",
    );
}

/// The file paths of a package (`dpkg-deb -c`), without `./`, folders left out.
fn deb_paths(deb: &Path) -> Vec<String> {
    let out = run(Command::new("dpkg-deb").arg("-c").arg(deb), "dpkg-deb -c");
    let mut paths: Vec<String> = out
        .lines()
        .filter(|l| !l.starts_with('d'))
        .filter_map(|l| l.split_whitespace().nth(5))
        .map(|p| p.trim_start_matches("./").to_string())
        .collect();
    paths.sort();
    paths
}

/// The file paths of a tarball, below its one top folder.
fn tar_paths(tarball: &Path) -> Vec<String> {
    let out = run(
        Command::new("tar").arg("-tzf").arg(tarball),
        "tar -t of the tarball",
    );
    let mut paths: Vec<String> = out
        .lines()
        .filter(|l| !l.ends_with('/'))
        .map(|l| l.split_once('/').map(|(_, p)| p).unwrap_or(l).to_string())
        .collect();
    paths.sort();
    paths
}

fn control_field(deb: &Path, field: &str) -> String {
    run(
        Command::new("dpkg-deb").arg("-f").arg(deb).arg(field),
        "dpkg-deb -f",
    )
    .trim()
    .to_string()
}

/// ELF `e_machine` of a file (62 x86-64, 183 AArch64).
fn elf_machine(path: &Path) -> u16 {
    let bytes = std::fs::read(path).expect("read binary");
    assert_eq!(&bytes[..4], b"\x7fELF", "{} is no ELF file", path.display());
    u16::from_le_bytes([bytes[18], bytes[19]])
}

#[test]
fn the_glibc_floor_check_reads_symbol_versions_and_fails_above_the_floor() {
    // The check itself: readelf's lines, and a binary linked here (glibc 2.36) is refused
    // under a floor below what it needs.
    let sample = "   5: 0000000000000000     0 FUNC    GLOBAL DEFAULT  UND getrandom@GLIBC_2.25 (7)\n\
                  \x20  6: 0000000000000000     0 FUNC    GLOBAL DEFAULT  UND memcpy@GLIBC_2.14 (8)\n\
                  \x20  7: 0000000000000000     0 FUNC    GLOBAL DEFAULT  UND __tls_get_addr@GLIBC_PRIVATE (9)\n\
                  \x20  8: 0000000000000000     0 FUNC    GLOBAL DEFAULT  UND fcntl64@GLIBC_2.28 (10)\n";
    let needs = glibc::parse_readelf(sample);
    assert_eq!(needs.len(), 3, "{needs:?}");
    assert_eq!(
        needs.iter().map(|n| n.version).max(),
        glibc::GlibcVersion::parse("2.28")
    );
    let host = PathBuf::from(env!("CARGO_BIN_EXE_rgs"));
    let floor_2_17 = glibc::GlibcVersion::parse("2.17").unwrap();
    let report = glibc::check_floor(&host, floor_2_17).expect("readelf runs");
    assert!(
        !report.above.is_empty(),
        "the test build needs nothing above glibc 2.17? {}",
        report.describe(&host, floor_2_17)
    );
    assert!(report.describe(&host, floor_2_17).contains("@GLIBC_2."));

    // The packaged binaries.
    for target in [AARCH64, X86_64] {
        let Some(b) = built(target) else { return };
        let tmp = tempfile::tempdir().unwrap();
        extract(&b.deb, tmp.path());
        let bin = tmp.path().join("usr/bin/rgs");
        let report = glibc::check_floor(&bin, glibc::JETPACK6_FLOOR).expect("readelf runs");
        let line = report.describe(&bin, glibc::JETPACK6_FLOOR);
        assert!(report.newest.is_some(), "no glibc needs read: {line}");
        if b.zig {
            assert!(report.above.is_empty(), "{target}: {line}");
        } else {
            // the test build packaged by `--profile dev` is linked against this machine's
            // glibc: its floor is reported, the release floor is the zigbuild's
            eprintln!("{target} (dev package, not a 2.35 build): {line}");
        }
    }
}

#[test]
fn both_architectures_package_the_same_paths_and_the_tarballs_the_same_files() {
    let (Some(arm), Some(amd)) = (built(AARCH64), built(X86_64)) else {
        return;
    };
    let arm_paths = deb_paths(&arm.deb);
    let amd_paths = deb_paths(&amd.deb);
    assert_eq!(arm_paths, amd_paths, "arm64 and amd64 packages differ");
    for want in [
        "usr/bin/rgs",
        "etc/rgs/spatial-aggregation.yaml",
        "etc/default/rgs",
        "usr/share/rgs/SHA256SUMS",
        "usr/share/rgs/plugins/dist/spatial-aggregation.wasm",
        "usr/share/rgs/plugins/dist/patch-threshold.wasm",
        "usr/share/rgs/plugins/dist/image-level.wasm",
        "usr/share/rgs/models/mnv2-human-patch.onnx",
        "usr/share/rgs/models/mnv2-human-patch.md",
        "usr/share/rgs/models/spatial-aggregation.rgsw",
        "usr/share/rgs/profiles/patch-threshold.yaml",
        "usr/share/rgs/schemas/profile.schema.json",
    ] {
        assert!(
            arm_paths.iter().any(|p| p == want),
            "{want} not in the package: {arm_paths:?}"
        );
    }
    for (unit, installed) in [
        (
            "deploy/systemd/rgs@.service",
            "lib/systemd/system/rgs@.service",
        ),
        (
            "deploy/systemd/rgs.sysusers.conf",
            "usr/lib/sysusers.d/rgs.conf",
        ),
    ] {
        if repo_root().join(unit).is_file() {
            assert!(arm_paths.iter().any(|p| p == installed), "{installed}");
        }
    }
    for b in [&arm, &amd] {
        assert_eq!(
            tar_paths(&b.tarball),
            deb_paths(&b.deb),
            "{} and {} hold different files",
            b.tarball.display(),
            b.deb.display()
        );
        // dist/SHA256SUMS names both artifacts and verifies
        let sums = std::fs::read_to_string(&b.sums).expect("SHA256SUMS beside the packages");
        for f in [&b.deb, &b.tarball] {
            let name = f.file_name().unwrap().to_string_lossy().to_string();
            assert!(sums.contains(&format!("  {name}\n")), "{name}: {sums}");
        }
        run(
            Command::new("sha256sum")
                .args(["--check", "--strict", "--quiet", "SHA256SUMS"])
                .current_dir(b.sums.parent().unwrap()),
            "sha256sum -c dist SHA256SUMS",
        );
        // the tree's own SHA256SUMS verifies every file of it
        let tmp = tempfile::tempdir().unwrap();
        extract(&b.deb, tmp.path());
        run(
            Command::new("sha256sum")
                .args(["--check", "--strict", "--quiet", "usr/share/rgs/SHA256SUMS"])
                .current_dir(tmp.path()),
            "sha256sum -c of the package's SHA256SUMS",
        );
        let listed = std::fs::read_to_string(tmp.path().join("usr/share/rgs/SHA256SUMS")).unwrap();
        assert_eq!(listed.lines().count() + 1, deb_paths(&b.deb).len());
    }
    assert_eq!(control_field(&arm.deb, "Architecture"), "arm64");
    assert_eq!(control_field(&amd.deb, "Architecture"), "amd64");
    assert_eq!(control_field(&arm.deb, "Version"), VERSION);
    // the arm64 package's glibc floor is at most JetPack 6's
    let depends = control_field(&arm.deb, "Depends");
    let libc = depends
        .strip_prefix("libc6 (>= ")
        .and_then(|r| r.split(')').next())
        .and_then(glibc::GlibcVersion::parse);
    assert!(
        libc.is_some_and(|v| v <= glibc::JETPACK6_FLOOR),
        "Depends: {depends}"
    );
    assert!(!control_field(&arm.deb, "Depends").contains("onnxruntime"));
    let tmp = tempfile::tempdir().unwrap();
    run(
        Command::new("dpkg-deb")
            .arg("-e")
            .arg(&arm.deb)
            .arg(tmp.path()),
        "dpkg-deb -e",
    );
    assert_eq!(
        std::fs::read_to_string(tmp.path().join("conffiles")).unwrap(),
        "/etc/default/rgs\n/etc/rgs/spatial-aggregation.yaml\n"
    );
    let x = tempfile::tempdir().unwrap();
    extract(&arm.deb, x.path());
    assert_eq!(
        elf_machine(&x.path().join("usr/bin/rgs")),
        183,
        "arm64 binary"
    );
    let y = tempfile::tempdir().unwrap();
    extract(&amd.deb, y.path());
    assert_eq!(
        elf_machine(&y.path().join("usr/bin/rgs")),
        62,
        "amd64 binary"
    );
}

pub fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

fn dpkg(args: &[&str]) -> Output {
    Command::new("dpkg")
        .args(args)
        .env("DEBIAN_FRONTEND", "noninteractive")
        .output()
        .expect("dpkg runs")
}

/// True when `dpkg -s rgs` says installed.
fn rgs_installed() -> bool {
    let s = dpkg(&["-s", "rgs"]);
    s.status.success()
        && String::from_utf8_lossy(&s.stdout).contains("Status: install ok installed")
}

#[test]
fn the_amd64_package_installs_with_dpkg_validates_from_its_paths_and_is_removed() {
    let Some(amd) = built(X86_64) else { return };
    if !is_root() {
        skip("dpkg -i needs root");
        return;
    }
    if rgs_installed() {
        skip("a package named rgs is already installed on this machine: not replaced by a test");
        return;
    }
    let ort = repo_root().join(".tools/onnxruntime/lib/libonnxruntime.so");
    let installed = |args: &[&str]| -> Output {
        Command::new("/usr/bin/rgs")
            .args(args)
            .current_dir("/")
            .env("ORT_DYLIB_PATH", &ort)
            .output()
            .expect("the installed rgs runs")
    };
    let deb = amd.deb.to_string_lossy().to_string();
    let purge = || {
        let _ = dpkg(&["--purge", "rgs"]);
    };
    let i = dpkg(&["-i", &deb]);
    if !i.status.success() {
        purge();
    }
    ok(&i, "dpkg -i");
    let result = std::panic::catch_unwind(|| {
        // every profile of /etc/rgs validates from the installed paths
        let profiles: Vec<String> = std::fs::read_dir("/etc/rgs")
            .expect("/etc/rgs")
            .flatten()
            .map(|e| e.path().to_string_lossy().to_string())
            .filter(|p| p.ends_with(".yaml"))
            .collect();
        assert!(!profiles.is_empty());
        // the installed profiles' cameras are the boat's: not on this machine
        let mut args = vec!["validate", "--no-sources"];
        args.extend(profiles.iter().map(String::as_str));
        let v = installed(&args);
        ok(&v, "rgs validate /etc/rgs/*.yaml");
        // the installed tree verifies against its own checksums
        run(
            Command::new("sha256sum")
                .args(["--check", "--strict", "--quiet", "usr/share/rgs/SHA256SUMS"])
                .current_dir("/"),
            "sha256sum -c /usr/share/rgs/SHA256SUMS",
        );
        let help = String::from_utf8_lossy(&installed(&["--help"]).stdout).to_string();
        if help.lines().any(|l| l.trim_start().starts_with("doctor")) {
            let d = installed(&["doctor"]);
            ok(&d, "rgs doctor");
        } else {
            eprintln!("rgs doctor: not in this build of rgs, not run");
        }
        // a programme's edit of its profile survives a reinstall (the profile is a conffile)
        let conf = Path::new("/etc/rgs/spatial-aggregation.yaml");
        let edited = format!(
            "{}# edited by the programme\n",
            std::fs::read_to_string(conf).unwrap()
        );
        std::fs::write(conf, &edited).unwrap();
        ok(&dpkg(&["-i", &deb]), "dpkg -i (reinstall)");
        assert_eq!(std::fs::read_to_string(conf).unwrap(), edited);
        // removed: the binary goes, the conffile stays until purge
        ok(&dpkg(&["-r", "rgs"]), "dpkg -r");
        assert!(!Path::new("/usr/bin/rgs").exists());
        assert!(!Path::new("/usr/share/rgs/models").exists());
        assert!(conf.exists(), "dpkg -r keeps a conffile");
        ok(&dpkg(&["--purge", "rgs"]), "dpkg --purge");
        assert!(!conf.exists());
    });
    purge();
    if let Err(e) = result {
        std::panic::resume_unwind(e);
    }
}
