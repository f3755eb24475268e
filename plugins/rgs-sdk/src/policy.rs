//! The trait a policy implements.

use rgs_policy_types::{Asset, Decision, FrameAnalysis, FrameContext, Metadata};

/// A decision policy. One value is created by [`Policy::init`] and asked to
/// decide frame after frame (the host may create a fresh one for every frame:
/// keep no state between frames that changes decisions).
pub trait Policy: Sized + 'static {
    /// Why `init` or `decide` failed. Its `Display` text is the whole message the host
    /// receives (the WIT functions' error string), so it quotes its cause, if it has one.
    type Error: std::fmt::Display;
    /// Static description: name, version, levels, settings schema, needs alpha.
    fn metadata() -> Metadata;
    /// Builds the policy from its settings (JSON object text) and assets.
    fn init(settings: &str, assets: Vec<Asset>) -> Result<Self, Self::Error>;
    /// Decides from one frame analysis.
    fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, Self::Error>;
    /// Decides from one frame analysis and what the boat knew when it was taken (WIT
    /// 1.1). The default ignores the context and calls [`Policy::decide`]; a policy that
    /// uses position, speed, depth or the budget implements this one too. A plugin built
    /// for WIT 1.0 is never given a context.
    fn decide_in(
        &mut self,
        frame: &FrameAnalysis,
        context: &FrameContext,
    ) -> Result<Decision, Self::Error> {
        let _ = context;
        self.decide(frame)
    }
}
