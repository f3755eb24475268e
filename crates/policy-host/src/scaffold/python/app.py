"""Policy `{{name}}`: deploy iff the mean `deploy` probability over all patches exceeds
alpha. Replace with your rule; keep `cases.yaml` passing (`rgs plugin test`).

A WebAssembly component of WIT rgs:policy@1.1.0 (the `wit/` folder beside this file),
built by componentize-py: `rgs plugin build .` (the command it runs is in README.md).
The host runs it sandboxed: a fresh interpreter for every frame (keep no state between
frames), no files, no network, a fixed clock and seeded randomness.
"""

import json

from componentize_py_types import Err
from wit_world import exports
from wit_world.exports.policy import Decision, FrameAnalysis, Level, PluginMetadata
from wit_world.imports import host

# The plugin's name: its metadata's, and `rgs plugin build` names the component after it.
NAME = "{{name}}"
VERSION = "0.1.0"

# The settings' JSON Schema, checked by the host before `init`: none yet.
SETTINGS_SCHEMA = {"type": "object", "additionalProperties": False}


def parse_settings(text: str) -> dict:
    """The settings (JSON object text): empty text or `{}`; any key is refused."""
    try:
        raw = json.loads(text) if text.strip() else {}
    except ValueError as e:
        raise Err(f"invalid settings: not JSON: {e}")
    if not isinstance(raw, dict):
        raise Err("invalid settings: not a JSON object")
    unknown = sorted(raw)
    if unknown:
        raise Err(f"invalid settings: unknown key(s) {', '.join(unknown)}: this policy takes none")
    return raw


class Policy(exports.Policy):
    def metadata(self) -> PluginMetadata:
        return PluginMetadata(
            name=NAME,
            version=VERSION,
            levels=[Level.PATCH, Level.IMAGE],
            settings_schema=json.dumps(SETTINGS_SCHEMA),
            needs_alpha=True,
        )

    def init(self, settings: str, assets) -> None:
        parse_settings(settings)

    def decide(self, analysis: FrameAnalysis) -> Decision:
        alpha = analysis.alpha
        if alpha is None:
            raise Err("this policy needs alpha (the profile's decision.alpha)")
        try:
            k = analysis.classes.index("deploy")
        except ValueError:
            raise Err(f"the model has no `deploy` class (classes: {', '.join(analysis.classes)})")
        n = len(analysis.classes)
        total, count = 0.0, 0
        for cam in analysis.cameras:
            patches = cam.rows * cam.cols
            if len(cam.probs) != patches * n:
                raise Err(f"camera {cam.id}: {len(cam.probs)} probabilities, expected {patches * n}")
            total += sum(cam.probs[k::n])
            count += patches
        score = min(max(total / max(count, 1), 0.0), 1.0)
        deploy = score > alpha
        reason = f"mean p(deploy) {score:.3f} {'>' if deploy else '<='} alpha {alpha:.3f}"
        # What the boat knew (WIT 1.1), and a line to the decision log.
        p = analysis.context.position
        at = f"{p.latitude:.5f}, {p.longitude:.5f}" if p else "no fix"
        host.log(host.LogLevel.DEBUG, f"frame {analysis.frame_index} ({at}): {reason}")
        return Decision(deploy=deploy, score=score, sides=[], coverage=None, reason=reason)
