"""The paper's claims: the numbers Ding & Li (2020) print, and the :class:`Claim` value every
analysis of :mod:`.analysis` returns (one row of the summary, claims.csv or a sensitivity
table).
"""
from __future__ import annotations

from dataclasses import dataclass

TABLE3 = {  # Table 3 of the paper (NFTSMC-LESO, SMC-LESO, LADRC), printed strings
    "rmse": ("0.0056", "0.0084", "0.0069"),
    "me": ("0.1006", "0.1027", "0.1005"),
    "mean_e": ("0.0002", "0.0011", "0.0007"),
    "robustness": ("98.5372%", "96.9951%", "99.1008%"),
}
METRIC_LABEL = {"rmse": "RMSE [rad]", "me": "ME [rad]", "mean_e": "MeanE [rad]",
                "robustness": "robustness [%]"}
FIG3 = {"afoa": "0.002", "foa": "0.014", "iga": "0.005"}   # minimum costs read in the text
FIG3_RATIOS = {"foa": "14.3", "iga": "40"}                 # AFOA's minimum as % of theirs
RATIOS3 = {"smc-leso": "66.67", "ladrc": "81.16"}          # RMSE of NFTSMC-LESO as % of theirs

#: docs/model.md entries a claim's reading rests on, as the report's section texts name them
#: (Case 1: the cost, #23; Case 2: pitch and the ESO numbers, #21 and #17; Case 3: the
#: channels and metrics on roll, #20). The statistics issue completes them per claim.
MODEL_ENTRIES = {"fig3": ("#23",), "fig8": ("#21", "#17"), "t3": ("#20",)}


@dataclass(frozen=True)
class Claim:
    """One claim of the paper and our verdict on it.

    ``verdict`` is the rule's outcome (a word of :mod:`.verdict`: reproduced, differs, holds,
    ...; what sensitivity compares); ``verdict_text`` is what the report prints (with the
    ratio or the tolerance; the verdict itself when None).
    """

    id: str
    claim: str
    paper: str
    ours: str
    verdict: str
    verdict_text: str | None = None
    readings: tuple[str, ...] = ()      # docs/model.md entries, e.g. ("#21", "#17")

    @property
    def shown(self) -> str:
        return self.verdict if self.verdict_text is None else self.verdict_text

    def row(self) -> dict:
        """The claims.csv / sensitivity.csv columns."""
        return {"id": self.id, "claim": self.claim, "paper": self.paper, "ours": self.ours,
                "verdict": self.shown}


def claim(cid: str, text: str, paper: str, ours: str, verdict: str,
          verdict_text: str | None = None) -> Claim:
    """A :class:`Claim` with the readings of its family (the id's prefix, :data:`MODEL_ENTRIES`)."""
    return Claim(cid, text, paper, ours, verdict, verdict_text,
                 MODEL_ENTRIES.get(cid.split("-", 1)[0], ()))
