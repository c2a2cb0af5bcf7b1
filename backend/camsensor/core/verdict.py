"""The verdict on a noise model: ok, caution or poor, its reasons, and the one best next step.

Every check is a Finding: what is wrong (with its numbers), how bad (poor: a filter using this
model is misled; caution: usable with care; note: worth knowing), and one action. The checks
that could give contradicting advice are decided together where they are made (quality_warnings:
e.g. a richer camera model is advised only when the distortion is pinned down and a shared lens
field is seen; otherwise covering the image corners comes first), so every finding carries one
consistent action. The verdict is the worst severity; the next step is the action of the most
fundamental finding of that severity (lowest `rank`: the calibration itself, then the target,
then the noise model, then the amount of data).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

__all__ = ["Finding", "NEXT_STEP_NONE", "verdict"]

SEVERITIES = ("ok", "caution", "poor")
_ORDER = {"note": 0, "caution": 1, "poor": 2}
NEXT_STEP_NONE = "none needed: the checks found nothing to fix"


@dataclass(frozen=True)
class Finding:
    code: str       # a stable name, e.g. "coverage_low"
    severity: str   # "poor" | "caution" | "note"
    message: str    # what is wrong, with its numbers
    action: str     # the one next step for it
    rank: int = 5   # lower: more fundamental, fix first

    def text(self) -> str:
        return f"{self.message}; {self.action}" if self.action else self.message

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def verdict(findings: list[Finding]) -> dict[str, Any]:
    """-> {"verdict", "reasons", "next_step", "warnings", "notes", "findings"} (JSON-safe).

    reasons: the messages of the findings at the verdict's own severity, most fundamental first;
    warnings: every poor and caution finding with its action (the result's warning lines);
    notes: the rest."""
    ordered = sorted(findings, key=lambda f: (-_ORDER[f.severity], f.rank))
    worst = max((_ORDER[f.severity] for f in findings), default=0)
    level = "poor" if worst == 2 else "caution" if worst == 1 else "ok"
    top = [f for f in ordered if _ORDER[f.severity] == worst and worst > 0]
    return {
        "verdict": level,
        "reasons": [f.message for f in top] or ["every check passed: the held-out images agree with R, and no "
                                                "model error or data shortage was found"],
        "next_step": top[0].action if top else NEXT_STEP_NONE,
        "warnings": [f.text() for f in ordered if f.severity != "note"],
        "notes": [f.text() for f in ordered if f.severity == "note"],
        "findings": [f.to_dict() for f in ordered],
    }
