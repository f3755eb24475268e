//! One module per released WIT version of `rgs:policy`, the Zed way: each keeps its
//! generated bindings private and converts them to and from the host's own types
//! ([`rgs_policy_types`]); [`Pre`] and [`Guest`] pick the module from the version the
//! plugin exports. A new version is a new frozen WIT folder, a new module here and a
//! new [`WitVersion`]; the older modules do not change.

/// The conversions every version's module shares, between its generated types (module
/// `w`: `exports::rgs::policy::policy`) and the host's ([`rgs_policy_types`] as `t`), and
/// the calls whose shape has not changed since 1.0: `metadata` and `init`. Each version's
/// module invokes it and adds its own `analysis` and `decide`.
macro_rules! shared_since_v1_0 {
    () => {
        fn level_to_wit(l: t::Level) -> w::Level {
            match l {
                t::Level::Patch => w::Level::Patch,
                t::Level::Image => w::Level::Image,
            }
        }

        fn level_from_wit(l: w::Level) -> t::Level {
            match l {
                w::Level::Patch => t::Level::Patch,
                w::Level::Image => t::Level::Image,
            }
        }

        fn cameras(cameras: &[t::Camera]) -> Vec<w::Camera> {
            cameras
                .iter()
                .map(|c| w::Camera {
                    id: c.id.clone(),
                    side: c.side.clone(),
                    rows: c.rows,
                    cols: c.cols,
                    probs: c.probs.clone(),
                })
                .collect()
        }

        fn decision(d: w::Decision) -> t::Decision {
            t::Decision {
                deploy: d.deploy,
                score: d.score,
                sides: d
                    .sides
                    .into_iter()
                    .map(|s| t::SideDecision {
                        side: s.side,
                        deploy: s.deploy,
                        score: s.score,
                    })
                    .collect(),
                coverage: d.coverage,
                reason: d.reason,
            }
        }

        pub(crate) fn metadata(
            g: &Plugin,
            store: &mut Store<StoreState>,
        ) -> wasmtime::Result<t::Metadata> {
            let m = g.rgs_policy_policy().call_metadata(store)?;
            Ok(t::Metadata {
                name: m.name,
                version: m.version,
                levels: m.levels.into_iter().map(level_from_wit).collect(),
                settings_schema: m.settings_schema,
                needs_alpha: m.needs_alpha,
            })
        }

        pub(crate) fn init(
            g: &Plugin,
            store: &mut Store<StoreState>,
            settings: &str,
            assets: &[t::Asset],
        ) -> wasmtime::Result<Result<(), crate::FailureCause>> {
            let assets: Vec<w::Asset> = assets
                .iter()
                .map(|a| w::Asset {
                    name: a.name.clone(),
                    bytes: a.bytes.clone(),
                })
                .collect();
            Ok(g.rgs_policy_policy()
                .call_init(store, settings, &assets)?
                .map_err(crate::FailureCause::InitFailed))
        }
    };
}

mod v1_0;
mod v1_1;

use crate::store::{Export, StoreState};
use rgs_policy_types::{Asset, Decision, FrameAnalysis, FrameContext, Metadata};
use wasmtime::component::{Instance, InstancePre, Linker};
use wasmtime::{Engine, Store};

/// A released version of the WIT package `rgs:policy` that this host runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum WitVersion {
    /// `rgs:policy@1.0.0` (`plugins/wit/v1.0.0`): the frame analysis alone.
    V1_0,
    /// `rgs:policy@1.1.0` (`plugins/wit/v1.1.0`): the frame context and `host.log`.
    V1_1,
}

impl WitVersion {
    /// Every version this host runs, oldest first.
    pub const ALL: [WitVersion; 2] = [WitVersion::V1_0, WitVersion::V1_1];

    /// The package version, as the component's export names it (`1.1.0`).
    pub fn as_str(self) -> &'static str {
        match self {
            WitVersion::V1_0 => "1.0.0",
            WitVersion::V1_1 => "1.1.0",
        }
    }

    /// The version named `s` (`1.0.0`), if this host knows it.
    pub fn parse(s: &str) -> Option<WitVersion> {
        WitVersion::ALL.into_iter().find(|v| v.as_str() == s)
    }

    /// The host interfaces a plugin of this version may import.
    pub(crate) fn host_imports(self) -> &'static [&'static str] {
        match self {
            WitVersion::V1_0 => &[],
            WitVersion::V1_1 => &[v1_1::HOST_INTERFACE],
        }
    }

    /// Defines this version's host interfaces in `linker`.
    pub(crate) fn add_host_imports(self, linker: &mut Linker<StoreState>) -> wasmtime::Result<()> {
        match self {
            WitVersion::V1_0 => Ok(()),
            WitVersion::V1_1 => v1_1::add_host(linker),
        }
    }
}

/// Whether `import` is the host's own interface of some WIT version (WIT 1.1's
/// `rgs:policy/host@1.1.0`): a pure plugin may import it.
pub fn is_host_import(import: &str) -> bool {
    WitVersion::ALL
        .iter()
        .any(|v| v.host_imports().contains(&import))
}

impl std::fmt::Display for WitVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A pre-instantiated plugin of one WIT version.
pub(crate) enum Pre {
    V1_0(v1_0::Pre),
    V1_1(v1_1::Pre),
}

impl Pre {
    /// Checks that `pre`'s component exports `version`'s world.
    pub(crate) fn new(version: WitVersion, pre: InstancePre<StoreState>) -> wasmtime::Result<Pre> {
        Ok(match version {
            WitVersion::V1_0 => Pre::V1_0(v1_0::Pre::new(pre)?),
            WitVersion::V1_1 => Pre::V1_1(v1_1::Pre::new(pre)?),
        })
    }

    /// The engine it was compiled for.
    pub(crate) fn engine(&self) -> &Engine {
        match self {
            Pre::V1_0(p) => p.engine(),
            Pre::V1_1(p) => p.engine(),
        }
    }

    /// The component's pre-instantiation.
    pub(crate) fn instance_pre(&self) -> &InstancePre<StoreState> {
        match self {
            Pre::V1_0(p) => p.instance_pre(),
            Pre::V1_1(p) => p.instance_pre(),
        }
    }

    /// A fresh instance in `store`.
    pub(crate) fn instantiate(&self, store: &mut Store<StoreState>) -> wasmtime::Result<Guest> {
        Ok(match self {
            Pre::V1_0(p) => Guest::V1_0(p.instantiate(store)?),
            Pre::V1_1(p) => Guest::V1_1(p.instantiate(store)?),
        })
    }
}

/// The exports of `instance` (an instance of `pre`'s component, made by hand) as `version`'s
/// guest.
pub(crate) fn guest_of(
    version: WitVersion,
    pre: &InstancePre<StoreState>,
    store: &mut Store<StoreState>,
    instance: &Instance,
) -> wasmtime::Result<Guest> {
    Ok(match version {
        WitVersion::V1_0 => Guest::V1_0(v1_0::PluginIndices::new(pre)?.load(store, instance)?),
        WitVersion::V1_1 => Guest::V1_1(v1_1::PluginIndices::new(pre)?.load(store, instance)?),
    })
}

/// One instance's exports, called with the host's types.
pub(crate) enum Guest {
    V1_0(v1_0::Plugin),
    V1_1(v1_1::Plugin),
}

impl Guest {
    /// `metadata()`.
    pub(crate) fn metadata(&self, store: &mut Store<StoreState>) -> wasmtime::Result<Metadata> {
        store.data_mut().calling = Some(Export::Metadata);
        match self {
            Guest::V1_0(g) => v1_0::metadata(g, store),
            Guest::V1_1(g) => v1_1::metadata(g, store),
        }
    }

    /// `init(settings, assets)`.
    pub(crate) fn init(
        &self,
        store: &mut Store<StoreState>,
        settings: &str,
        assets: &[Asset],
    ) -> wasmtime::Result<Result<(), crate::FailureCause>> {
        store.data_mut().calling = Some(Export::Init);
        match self {
            Guest::V1_0(g) => v1_0::init(g, store, settings, assets),
            Guest::V1_1(g) => v1_1::init(g, store, settings, assets),
        }
    }

    /// `decide(analysis)`; a version without a context is not given one.
    pub(crate) fn decide(
        &self,
        store: &mut Store<StoreState>,
        analysis: &FrameAnalysis,
        context: &FrameContext,
    ) -> wasmtime::Result<Result<Decision, crate::FailureCause>> {
        store.data_mut().calling = Some(Export::Decide);
        match self {
            Guest::V1_0(g) => v1_0::decide(g, store, analysis),
            Guest::V1_1(g) => v1_1::decide(g, store, analysis, context),
        }
    }
}
