"""A Python policy plugin with the mistakes a researcher makes, for the host's tests:
its `bug` setting picks one. The host must name the function, the wrong type and the
line of this file where the traceback shows it, instead of a trap inside
componentize-py's runtime.
"""

import json

from wit_world import exports
from wit_world.exports.policy import Decision, Level, PluginMetadata, SideDecision

_bug = "none"


def ratio(deploy, others):
    return deploy / others


class Policy(exports.Policy):
    def metadata(self):
        return PluginMetadata(
            name="broken-py",
            version="0.1.0",
            levels=[Level.PATCH, Level.IMAGE],
            settings_schema=json.dumps({"type": "object"}),
            needs_alpha=False,
        )

    def init(self, settings, assets):
        global _bug
        _bug = json.loads(settings).get("bug", "none")
        if _bug == "init-raises":
            limits = {}
            print(limits["max_coral"])

    def decide(self, analysis):
        if _bug == "dict":
            return {"deploy": True, "score": 0.5, "reason": "a dict"}
        if _bug == "none-returned":
            return None
        if _bug == "score-text":
            return Decision(deploy=True, score="high", sides=[], coverage=None, reason="text")
        if _bug == "side-dict":
            return Decision(
                deploy=True, score=0.5, sides=[{"side": "port"}], coverage=None, reason="sides"
            )
        if _bug == "zero-division":
            return Decision(deploy=True, score=ratio(1, 0), sides=[], coverage=None, reason="x")
        return Decision(deploy=True, score=0.5, sides=[], coverage=None, reason="ok")
