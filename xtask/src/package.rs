//! The installable tree of `cargo xtask dist`, and the Debian package and tarball made from
//! it (the same files in both):
//!
//! | path | what |
//! | --- | --- |
//! | `/usr/bin/rgs` | the binary |
//! | `/usr/share/rgs/plugins/dist/` | the built policy plugins and their `SHA256SUMS` |
//! | `/usr/share/rgs/models/` | the models (`.onnx`, `.rgsw`), their cards (`.md`) and metadata |
//! | `/usr/share/rgs/profiles/` | the shipped profiles (their `../models`, `../plugins` resolve here) |
//! | `/usr/share/rgs/schemas/` | the profile and decision-log JSON Schemas |
//! | `/etc/rgs/spatial-aggregation.yaml` | the example profile (a conffile), absolute paths |
//! | `/etc/default/rgs` | the units' site settings (a conffile: `ORT_DYLIB_PATH`, ...) |
//! | `/lib/systemd/system/rgs@.service` | the unit (`deploy/systemd/`), when the checkout has it |
//! | `/usr/lib/sysusers.d/rgs.conf` | the unit's user `rgs`, created by `systemd-sysusers` at install |
//! | `/usr/share/rgs/SHA256SUMS` | every other file of the tree, `sha256sum -c` from `/` |
//!
//! ONNX Runtime is not packaged: `rgs` loads it at run time (`ORT_DYLIB_PATH`), and which
//! build a machine needs (CPU, CUDA, the JetPack GPU wheel) is the machine's (README,
//! "Jetson").

use crate::dist_args::DistArgs;
use crate::glibc::GlibcVersion;
use crate::util;
use anyhow::{Context, Result, bail};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};

/// The example profile installed in `/etc/rgs/` (made from the shipped one of that name).
pub const EXAMPLE_PROFILE: &str = "spatial-aggregation.yaml";

/// Where the example profile's relative paths go when installed: (prefix in the shipped
/// profile, installed prefix). Any other `../` left over fails the packaging.
pub const INSTALLED_PATHS: &[(&str, &str)] = &[
    ("../models/", "/usr/share/rgs/models/"),
    ("../plugins/dist/", "/usr/share/rgs/plugins/dist/"),
    ("../schemas/", "/usr/share/rgs/schemas/"),
    ("../demo/frames/", "/var/lib/rgs/frames/"),
    ("../out/", "/var/lib/rgs/"),
    ("../.cache/", "/var/cache/rgs/"),
];

/// The conffiles: a programme's edits survive an upgrade.
pub const CONFFILES: &[&str] = &["/etc/default/rgs", "/etc/rgs/spatial-aggregation.yaml"];

/// `postinst`: the unit's user (sysusers), and systemd told of the new unit where it runs.
const POSTINST: &str = "#!/bin/sh\nset -e\n\
if [ \"$1\" = configure ]; then\n\
  if [ -f /usr/lib/sysusers.d/rgs.conf ] && command -v systemd-sysusers >/dev/null; then\n\
    systemd-sysusers rgs.conf\n\
  fi\n\
  install -d -m 0750 /var/lib/rgs\n\
  if getent passwd rgs >/dev/null; then chown rgs:rgs /var/lib/rgs; fi\n\
  if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi\n\
fi\n";

/// `postrm`: systemd forgets the removed unit (the user and /var/lib/rgs stay: Debian's way).
const POSTRM: &str = "#!/bin/sh\nset -e\n\
if [ -d /run/systemd/system ]; then systemctl daemon-reload || true; fi\n";

/// Model files left out of the package: training artifacts the runtime never reads.
const MODEL_EXCLUDED_EXT: &[&str] = &["pt", "npz"];

/// The artifacts of one `cargo xtask dist`.
#[derive(Debug)]
pub struct Made {
    pub deb: PathBuf,
    pub tarball: PathBuf,
    pub sums: PathBuf,
}

/// Debian's name of the architecture.
pub fn deb_arch(target: &str) -> Result<&'static str> {
    match target.split('-').next() {
        Some("aarch64") => Ok("arm64"),
        Some("x86_64") => Ok("amd64"),
        _ => bail!("no Debian architecture for {target}"),
    }
}

pub fn make(
    root: &Path,
    args: &DistArgs,
    bin: &Path,
    out: &Path,
    libc_floor: GlibcVersion,
) -> Result<Made> {
    let version = env!("CARGO_PKG_VERSION");
    let arch = deb_arch(&args.target)?;
    let name = format!("rgs-{version}-{}", args.target);
    let stage = out.join("stage").join(&name);
    if stage.exists() {
        std::fs::remove_dir_all(&stage).with_context(|| format!("removing {}", stage.display()))?;
    }
    let copy = |from: &Path, to: &str| -> Result<()> {
        let dest = stage.join(to);
        std::fs::create_dir_all(dest.parent().context("no parent")?)?;
        std::fs::copy(from, &dest)
            .with_context(|| format!("copying {} to {}", from.display(), dest.display()))?;
        Ok(())
    };
    copy(bin, "usr/bin/rgs")?;
    if !args.zig() {
        // the test build's debug info (hundreds of MB) is no part of a package
        util::run(
            root,
            "strip",
            &[
                "--strip-debug",
                &stage.join("usr/bin/rgs").to_string_lossy(),
            ],
        )?;
    }
    for (dir, dest, keep) in [
        ("plugins/dist", "usr/share/rgs/plugins/dist", None),
        ("models", "usr/share/rgs/models", Some(MODEL_EXCLUDED_EXT)),
        ("profiles", "usr/share/rgs/profiles", None),
        ("schemas", "usr/share/rgs/schemas", None),
    ] {
        for f in files_of(&root.join(dir))? {
            let ext = f.extension().map(|e| e.to_string_lossy().to_string());
            if keep.is_some_and(|ex| ext.as_deref().is_some_and(|e| ex.contains(&e))) {
                continue;
            }
            let fname = f
                .file_name()
                .context("no name")?
                .to_string_lossy()
                .to_string();
            copy(&f, &format!("{dest}/{fname}"))?;
        }
    }
    let example = installed_profile(&root.join("profiles").join(EXAMPLE_PROFILE))?;
    let etc = stage.join("etc").join("rgs");
    std::fs::create_dir_all(&etc)?;
    std::fs::write(etc.join(EXAMPLE_PROFILE), example)?;
    copy(&root.join("deploy/default/rgs"), "etc/default/rgs")?;
    for (from, to) in [
        (
            "deploy/systemd/rgs@.service",
            "lib/systemd/system/rgs@.service",
        ),
        (
            "deploy/systemd/rgs.sysusers.conf",
            "usr/lib/sysusers.d/rgs.conf",
        ),
    ] {
        let from = root.join(from);
        if from.is_file() {
            copy(&from, to)?;
        } else {
            eprintln!(
                "xtask: {} does not exist: the package goes without {to}",
                from.display()
            );
        }
    }
    copy(&root.join("README.md"), "usr/share/doc/rgs/README.md")?;
    // the guides by reader that `rgs --help` names
    for f in files_of(&root.join("docs"))? {
        if f.extension().is_some_and(|e| e == "md")
            && let Some(name) = f.file_name()
        {
            copy(&f, &format!("usr/share/doc/rgs/{}", name.to_string_lossy()))?;
        }
    }
    write_sums(&stage)?;
    let debian = stage.join("DEBIAN");
    std::fs::create_dir_all(&debian)?;
    std::fs::write(
        debian.join("control"),
        control(
            version,
            arch,
            &depends(bin, libc_floor)?,
            installed_kib(&stage)?,
        ),
    )?;
    let mut conffiles = String::new();
    for c in CONFFILES {
        conffiles.push_str(c);
        conffiles.push('\n');
    }
    std::fs::write(debian.join("conffiles"), conffiles)?;
    for (name, text) in [("postinst", POSTINST), ("postrm", POSTRM)] {
        let f = debian.join(name);
        std::fs::write(&f, text)?;
        std::fs::set_permissions(&f, std::os::unix::fs::PermissionsExt::from_mode(0o755))?;
    }
    let deb = out.join(format!("rgs_{version}_{arch}.deb"));
    util::run(
        root,
        "dpkg-deb",
        &[
            "--root-owner-group",
            "-Zgzip",
            "--build",
            &stage.to_string_lossy(),
            &deb.to_string_lossy(),
        ],
    )?;
    let tarball = out.join(format!("{name}.tar.gz"));
    let parent = stage
        .parent()
        .context("no parent")?
        .to_string_lossy()
        .to_string();
    util::run(
        root,
        "tar",
        &[
            "--sort=name",
            "--owner=0",
            "--group=0",
            "--numeric-owner",
            "--exclude=DEBIAN",
            "-czf",
            &tarball.to_string_lossy(),
            "-C",
            &parent,
            &name,
        ],
    )?;
    let sums = out.join("SHA256SUMS");
    write_artifact_sums(out, &sums)?;
    Ok(Made { deb, tarball, sums })
}

/// The shipped profile with its relative paths made the installed ones, and a header.
pub fn installed_profile(shipped: &Path) -> Result<String> {
    let text = std::fs::read_to_string(shipped)
        .with_context(|| format!("reading {}", shipped.display()))?;
    let mut out = String::from(
        "# Installed by the rgs package as a conffile: edit it for the boat (an upgrade keeps\n\
         # your version). Run it as the service `rgs@spatial-aggregation` or with\n\
         # `rgs run --profile /etc/rgs/spatial-aggregation.yaml`; frames are read from and\n\
         # outputs written under /var/lib/rgs/.\n",
    );
    for (n, line) in text.lines().enumerate() {
        let mut line = line.to_string();
        for (from, to) in INSTALLED_PATHS {
            line = line.replace(from, to);
        }
        if line.contains("../") {
            bail!(
                "{}:{}: a relative path with no installed place (add it to INSTALLED_PATHS in xtask/src/package.rs): {line}",
                shipped.display(),
                n + 1
            );
        }
        out.push_str(&line);
        out.push('\n');
    }
    Ok(out)
}

/// `Depends:` from the binary's `NEEDED` libraries: glibc at the newest version a symbol
/// needs, and libgcc-s1 when it links `libgcc_s` (the zig-linked build unwinds without it).
fn depends(bin: &Path, libc: GlibcVersion) -> Result<String> {
    let out = std::process::Command::new("readelf")
        .args(["--dynamic", "--wide"])
        .arg(bin)
        .output()
        .context("running readelf")?;
    let text = String::from_utf8_lossy(&out.stdout);
    let mut deps = vec![format!("libc6 (>= {libc})")];
    if text.contains("[libgcc_s.so.1]") {
        deps.push("libgcc-s1".to_string());
    }
    Ok(deps.join(", "))
}

fn control(version: &str, arch: &str, depends: &str, kib: u64) -> String {
    format!(
        "Package: rgs\n\
         Version: {version}\n\
         Architecture: {arch}\n\
         Maintainer: RGS project <rgs@example.invalid>\n\
         Installed-Size: {kib}\n\
         Depends: {depends}\n\
         Section: science\n\
         Priority: optional\n\
         Homepage: https://example.invalid/reef-guidance-system\n\
         Description: Reef Guidance System: coral reseeding decisions on a restoration vessel\n \
         The rgs runtime (frames to drop decisions), the built policy plugins, the models\n \
         and their cards, the shipped profiles and schemas, an example profile in /etc/rgs\n \
         and the rgs@.service unit.\n \
         .\n \
         ONNX Runtime is loaded at run time and is not part of this package: point\n \
         ORT_DYLIB_PATH at the libonnxruntime.so of the build this machine needs (on a\n \
         Jetson, the JetPack GPU wheel's).\n"
    )
}

/// Regular files directly in `dir`, sorted by name.
fn files_of(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    Ok(files)
}

/// Every file under `dir` (recursively), as paths relative to it, sorted.
fn tree(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut todo = vec![PathBuf::new()];
    while let Some(rel) = todo.pop() {
        for e in std::fs::read_dir(dir.join(&rel))? {
            let e = e?;
            let r = rel.join(e.file_name());
            if e.file_type()?.is_dir() {
                todo.push(r);
            } else {
                out.push(r);
            }
        }
    }
    out.sort();
    Ok(out)
}

fn sha256_file(path: &Path) -> Result<String> {
    let mut f = std::fs::File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut h = Sha256::new();
    std::io::copy(&mut f, &mut h)?;
    Ok(hex::encode(h.finalize()))
}

/// `usr/share/rgs/SHA256SUMS`: every file of the tree, relative to `/`.
fn write_sums(stage: &Path) -> Result<()> {
    let mut text = String::new();
    for rel in tree(stage)? {
        text.push_str(&format!(
            "{}  {}\n",
            sha256_file(&stage.join(&rel))?,
            rel.display()
        ));
    }
    std::fs::write(stage.join("usr/share/rgs/SHA256SUMS"), text)?;
    Ok(())
}

/// `dist/SHA256SUMS`: each package and tarball in the folder.
fn write_artifact_sums(out: &Path, sums: &Path) -> Result<()> {
    let mut text = String::new();
    for f in files_of(out)? {
        let n = f
            .file_name()
            .context("no name")?
            .to_string_lossy()
            .to_string();
        if n.ends_with(".deb") || n.ends_with(".tar.gz") {
            text.push_str(&format!("{}  {n}\n", sha256_file(&f)?));
        }
    }
    std::fs::write(sums, text)?;
    Ok(())
}

fn installed_kib(stage: &Path) -> Result<u64> {
    let mut bytes = 0;
    for rel in tree(stage)? {
        bytes += std::fs::metadata(stage.join(rel))?.len();
    }
    Ok(bytes.div_ceil(1024))
}
