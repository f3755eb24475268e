"""coral-guard: an example RGS decision policy written in Python.

Built into a WebAssembly component by componentize-py against the frozen WIT of
rgs:policy@1.0.0 (plugins/wit/v1.0.0), exactly as a researcher would do it:

    componentize-py -d plugins/wit/v1.0.0 -w plugin componentize app \
        -p plugins/examples/coral-guard-py -o coral-guard-py.wasm

(`cargo xtask setup` and `cargo xtask plugins` run that command.) The rule: deploy when the
share of `deploy` patches exceeds alpha (the paper's thresholding), but never over live coral:
a frame (or a side) whose coral coverage is above `max_coral` is held whatever its ratio.

The host runs it in a deny-all WASI context: no files, no network, no environment, a fixed
clock and seeded randomness, so the same frames always give the same decisions.
"""

import json

from componentize_py_types import Err
from wit_world import exports
from wit_world.exports.policy import (
    Decision,
    FrameAnalysis,
    Level,
    PluginMetadata,
    SideDecision,
)

SETTINGS_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "coral-guard settings",
    "type": "object",
    "additionalProperties": False,
    "properties": {
        "max_coral": {
            "description": "Largest coral coverage (fraction of coral patches) at which a drop is still allowed.",
            "type": "number",
            "minimum": 0,
            "maximum": 1,
            "default": 0.25,
        },
        "ratio": {
            "description": "paper: deploy / (no_deploy + coral) patches; research: deploy / all patches.",
            "enum": ["paper", "research"],
            "default": "paper",
        },
    },
}


class Settings:
    def __init__(self, text: str) -> None:
        try:
            raw = json.loads(text) if text.strip() else {}
        except ValueError as e:
            raise Err(f"settings are not JSON: {e}")
        if not isinstance(raw, dict):
            raise Err("settings must be a JSON object")
        unknown = sorted(set(raw) - set(SETTINGS_SCHEMA["properties"]))
        if unknown:
            raise Err(f"unknown setting(s): {', '.join(unknown)}")
        self.max_coral = raw.get("max_coral", 0.25)
        if isinstance(self.max_coral, bool) or not isinstance(self.max_coral, (int, float)):
            raise Err("max_coral must be a number")
        if not 0.0 <= self.max_coral <= 1.0:
            raise Err(f"max_coral must be in [0, 1], got {self.max_coral}")
        self.ratio = raw.get("ratio", "paper")
        if self.ratio not in ("paper", "research"):
            raise Err(f"ratio must be `paper` or `research`, got {self.ratio!r}")


def class_index(classes, name):
    try:
        return classes.index(name)
    except ValueError:
        raise Err(f"the model has no `{name}` class (classes: {', '.join(classes)})")


def count(cameras, k_deploy, k_coral, n_classes):
    """Patches whose argmax is deploy / coral, and all patches, over `cameras`."""
    deploy = coral = total = 0
    for cam in cameras:
        probs = cam.probs
        want = cam.rows * cam.cols * n_classes
        if len(probs) != want:
            raise Err(f"camera {cam.id}: {len(probs)} probabilities, expected {want}")
        for p in range(cam.rows * cam.cols):
            row = probs[p * n_classes : (p + 1) * n_classes]
            best = max(range(n_classes), key=lambda k: (row[k], -k))
            total += 1
            if best == k_deploy:
                deploy += 1
            elif best == k_coral:
                coral += 1
    return deploy, coral, total


class Rule:
    def __init__(self, settings: Settings, alpha: float) -> None:
        self.settings = settings
        self.alpha = alpha

    def judge(self, deploy, coral, total):
        """(deploy?, score, coverage) of one pool of patches."""
        coverage = coral / total if total else 0.0
        if self.settings.ratio == "paper":
            others = total - deploy
            score = 1.0 if others == 0 else deploy / others
        else:
            score = deploy / total if total else 0.0
        score = min(score, 1.0)
        ok = score > self.alpha and coverage <= self.settings.max_coral
        return ok, score, coverage


_settings = Settings("{}")


class Policy(exports.Policy):
    def metadata(self) -> PluginMetadata:
        return PluginMetadata(
            name="coral-guard-py",
            version="1.0.0",
            levels=[Level.PATCH],
            settings_schema=json.dumps(SETTINGS_SCHEMA),
            needs_alpha=True,
        )

    def init(self, settings: str, assets) -> None:
        global _settings
        if assets:
            raise Err(f"coral-guard takes no assets, got: {', '.join(a.name for a in assets)}")
        _settings = Settings(settings)

    def decide(self, analysis: FrameAnalysis) -> Decision:
        if analysis.alpha is None:
            raise Err("coral-guard needs alpha (the profile's decision threshold)")
        if analysis.level != Level.PATCH:
            raise Err("coral-guard decides from patch-level analyses only")
        n = len(analysis.classes)
        k_deploy = class_index(analysis.classes, "deploy")
        k_coral = class_index(analysis.classes, "coral")
        rule = Rule(_settings, analysis.alpha)

        sides = []
        seen = []
        for cam in analysis.cameras:
            if cam.side not in seen:
                seen.append(cam.side)
        if len(seen) > 1:
            for side in seen:
                cams = [c for c in analysis.cameras if c.side == side]
                ok, score, _ = rule.judge(*count(cams, k_deploy, k_coral, n))
                sides.append(SideDecision(side=side, deploy=ok, score=score))

        d, c, t = count(analysis.cameras, k_deploy, k_coral, n)
        ok, score, coverage = rule.judge(d, c, t)
        if ok:
            reason = f"deploy: ratio {score:.2f} > alpha {analysis.alpha:.2f}, coral {coverage:.0%}"
        elif coverage > _settings.max_coral:
            reason = f"hold: coral {coverage:.0%} > {_settings.max_coral:.0%} (live coral below)"
        else:
            reason = f"hold: ratio {score:.2f} <= alpha {analysis.alpha:.2f}"
        return Decision(deploy=ok, score=score, sides=sides, coverage=coverage, reason=reason)
