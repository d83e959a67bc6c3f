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
ROBUST_GAP = "0.56"   # pp: LADRC - NFTSMC-LESO robustness, Table 3 (99.1008 - 98.5372)
RATIOS3 = {"smc-leso": "66.67", "ladrc": "81.16"}          # RMSE of NFTSMC-LESO as % of theirs

#: docs/model.md entries a claim's reading rests on, by id prefix (the longest prefix that
#: matches wins): Case 1 (horizon #18, cost #23, failure cost #26; AFOA's encoding and
#: BestSmell #24 and its step cap #27), Case 2 (gust law and hold #3, amplitude #4, ESO numbers
#: #17, pitch #21, robustness form #22, failures #26), Case 3 (gust #3, the controllers' laws
#: #13, #15, #16, the eq. (52) jump #19 that sets ME, roll #20, metric forms #22, failures #26)
MODEL_ENTRIES = {
    "fig3": ("#18", "#23", "#26"),
    "fig3-afoa": ("#18", "#23", "#24", "#26", "#27"),
    "fig3-ratio": ("#18", "#23", "#24", "#26", "#27"),
    "fig3-superior": ("#18", "#23", "#24", "#26", "#27"),
    "fig8": ("#3", "#4", "#17", "#21", "#22", "#26"),
    "t3": ("#3", "#20", "#22", "#26"),
    "t3-rmse": ("#3", "#20", "#22", "#26"),
    "t3-me": ("#3", "#19", "#20", "#22", "#26"),
    "t3-order": ("#3", "#13", "#15", "#16", "#19", "#20", "#22", "#26"),
    "t3-ratio": ("#3", "#13", "#15", "#16", "#20", "#22", "#26"),
    "t3-robust": ("#3", "#13", "#16", "#20", "#22", "#26"),
}
#: the control law each Table 3 controller rests on (docs/model.md)
LAW_ENTRY = {"nftsmc-leso": "#13", "smc-leso": "#15", "ladrc": "#16"}


def readings(cid: str) -> tuple[str, ...]:
    """The docs/model.md entries of claim ``cid`` (:data:`MODEL_ENTRIES`; a Table 3 number
    adds its controller's law)."""
    best = max((k for k in MODEL_ENTRIES if cid == k or cid.startswith(k + "-")), key=len,
               default=None)
    out = MODEL_ENTRIES.get(best, ())
    law = next((e for c, e in LAW_ENTRY.items() if cid.startswith("t3-") and cid.endswith(c)
                and not cid.startswith(("t3-ratio", "t3-order"))), None)
    if law and law not in out:
        out = tuple(sorted(out + (law,), key=lambda e: int(e[1:])))
    return out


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
    readings: tuple[str, ...] = ()      # docs/model.md entries, e.g. ("#17", "#21")
    note: str = ""                      # why it is not decided (smallest p, failed channel)

    @property
    def shown(self) -> str:
        return self.verdict if self.verdict_text is None else self.verdict_text

    def row(self) -> dict:
        """The claims.csv / sensitivity.csv columns."""
        return {"id": self.id, "claim": self.claim, "paper": self.paper, "ours": self.ours,
                "verdict": self.shown, "rests_on": " ".join(self.readings)}


def claim(cid: str, text: str, paper: str, ours: str, verdict: str,
          verdict_text: str | None = None, note: str = "") -> Claim:
    """A :class:`Claim` with the readings of its id (:func:`readings`)."""
    return Claim(cid, text, paper, ours, verdict, verdict_text, readings(cid), note)
