//! RGS operational profiles.
//!
//! A profile (YAML, `version: 1`) fixes every choice for one vessel and one programme:
//! labeling scheme, classifier and its model, cameras, fusion, decision policy and α,
//! dispenser and outputs. This crate reads profiles ([`load`]), checks what they mean
//! ([`semantic`]), describes them as a JSON Schema ([`schema`]) and reports problems as
//! [`Diagnostic`]s that name the file, line, column and key path.

pub mod checked;
pub mod diagnostic;
pub mod dispenser;
pub mod gps;
pub mod hints;
pub mod load;
pub mod model;
pub mod newtypes;
pub mod plugins;
pub mod reference;
pub mod retention;
pub mod schema;
pub mod semantic;
pub mod stream;
pub mod vessel;
pub mod yaml;

pub use checked::{
    Checked, LoadError, Loaded, ProfileInput, Unloadable, check as check_profile,
    check_with as check_profile_with, load, load_source,
};
pub use diagnostic::{Diagnostic, Pass, Position, Severity};
pub use dispenser::*;
pub use gps::{Gps, GpsError, GpsInput, MaxSpeedMps, NmeaSerial, NmeaUdp, SenderAddr};
pub use load::{ParsedProfile, ReadError, SourceText, parse, read_file, read_stream};
pub use model::*;
pub use newtypes::{
    BaudRate, CORAL_CLASS, ClassList, DEPLOY_CLASS, DevicePath, FixAgeMs, FovDegrees, HostPort, Id,
    Label, NonNegative, PROFILE_VERSION, Positive, RelPath, STANDARD_BAUD_RATES, Sha256,
    UnitInterval, ValueError, Version,
};
pub use plugins::{OciRef, OciRefError, PluginRef, Plugins, Trust};
pub use retention::{ByteSize, ByteSizeError, Retention};
pub use semantic::{MAX_PINNED_BYTES, Pinned, SemanticOptions, SemanticReport, check, sha256_file};
pub use stream::{FrameCopies, JpegQuality, RtspSource, RtspTransport, RtspUrl, RtspUrlError};
pub use vessel::*;
