"""FDII report (paper section 4.B): verdicts, attack class, evidence and the unsafe region."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from proto.envelope import message
from proto.keys import check_vehicle_id
from proto.scan import MAX_COORD_M, _vid
from proto.wire import Reader, pack_array

#: Attack class per vehicle per frame. UNVERIFIED: no neighbour had a view of the area.
ATTACK_CLASSES = ("NONE", "NEO", "PRA1", "PRA2", "PRA3", "AO", "UNVERIFIED")
#: Verdict per box / residual cluster.
VERDICTS = ("REAL", "FAKE", "HIDDEN", "UNVERIFIED", "DISAGREE", "EXPLAINED")
SUBJECTS = ("box", "residual")


@dataclass(frozen=True, eq=False)
class Verdict:
    """The decision for one box k (Lemma 2, first part) or one residual cluster (second part).

    ``evidence`` holds the numbers behind it, e.g. ``points_outside`` (|P(O^b_k) \\ U_jk|),
    ``points_total``, ``overlap_area_m2`` (|P(O^u_A) cap U^u_j|), ``visible_fraction``
    (share of the area inside the neighbours' free-space/view).
    """

    subject: str
    index: int
    verdict: str
    attack_class: str
    polygon_m: np.ndarray
    neighbours: tuple[str, ...] = ()
    evidence: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.subject not in SUBJECTS or self.verdict not in VERDICTS or self.attack_class not in ATTACK_CLASSES:
            raise ValueError(f"bad verdict fields {self.subject!r}/{self.verdict!r}/{self.attack_class!r}")
        object.__setattr__(self, "polygon_m", np.asarray(self.polygon_m, dtype=np.float64).reshape(-1, 2))

    def to_body(self) -> dict[str, Any]:
        return {"subject": self.subject, "index": self.index, "verdict": self.verdict,
                "attack_class": self.attack_class, "polygon_m": pack_array(self.polygon_m),
                "neighbours": list(self.neighbours), "evidence": dict(self.evidence)}

    @classmethod
    def from_body(cls, r: Reader) -> "Verdict":
        return cls(r.str("subject", SUBJECTS), r.int("index", 0, 1 << 20), r.str("verdict", VERDICTS),
                   r.str("attack_class", ATTACK_CLASSES),
                   r.array("polygon_m", np.float64, (None, 2), max_elements=8192,
                           lo=-MAX_COORD_M, hi=MAX_COORD_M),
                   tuple(r.str_list("neighbours", max_items=64)), r.float_map("evidence"))


@dataclass(frozen=True, eq=False)
class UnsafePolygon:
    """One convex piece of the unsafe region (Theorem 1): vertices CCW and half-planes.

    ``a_l`` (n, 2) and ``b_l`` (n,) with h_l(s) = a_l . s + b_l <= 0 for every l inside the
    piece; hbar(s) = max_l h_l(s) >= 0 is outside (the controller's barrier).
    ``source`` says why it is unsafe: ``verified`` (intersection of victim and neighbour
    areas), ``unverified`` (no neighbour view: kept as the victim saw it), ``neighbour``
    (seen only by a neighbour: a hidden obstacle), ``disagree``.
    """

    vertices_m: np.ndarray
    a_l: np.ndarray
    b_l: np.ndarray
    source: str = "verified"

    SOURCES = ("verified", "unverified", "neighbour", "disagree", "own")

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices_m, dtype=np.float64).reshape(-1, 2)
        a = np.asarray(self.a_l, dtype=np.float64).reshape(-1, 2)
        b = np.asarray(self.b_l, dtype=np.float64).reshape(-1)
        if a.shape[0] != b.shape[0]:
            raise ValueError("UnsafePolygon a_l and b_l lengths differ")
        if self.source not in self.SOURCES:
            raise ValueError(f"UnsafePolygon.source {self.source!r} not in {self.SOURCES}")
        object.__setattr__(self, "vertices_m", v)
        object.__setattr__(self, "a_l", a)
        object.__setattr__(self, "b_l", b)

    def to_body(self) -> dict[str, Any]:
        return {"vertices_m": pack_array(self.vertices_m), "a_l": pack_array(self.a_l),
                "b_l": pack_array(self.b_l), "source": self.source}

    @classmethod
    def from_body(cls, r: Reader) -> "UnsafePolygon":
        return cls(r.array("vertices_m", np.float64, (None, 2), max_elements=8192,
                           lo=-MAX_COORD_M, hi=MAX_COORD_M),
                   r.array("a_l", np.float64, (None, 2), max_elements=8192),
                   r.array("b_l", np.float64, (None,), max_elements=4096),
                   r.str("source", cls.SOURCES))


@message
@dataclass(frozen=True)
class FdiiReport:
    """Per vehicle per frame (``v2v/v1/veh/{id}/fdii``)."""

    KIND = "FdiiReport"
    vehicle_id: str
    seq: int
    stamp_ns: int
    attack_class: str
    verdicts: tuple[Verdict, ...] = ()
    unsafe_region: tuple[UnsafePolygon, ...] = ()
    neighbours_used: tuple[str, ...] = ()
    neighbours_missing: tuple[str, ...] = ()
    disagreement: bool = False
    stage_ms: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_vehicle_id(self.vehicle_id)
        if self.attack_class not in ATTACK_CLASSES:
            raise ValueError(f"attack_class {self.attack_class!r} not in {ATTACK_CLASSES}")

    def to_body(self) -> dict[str, Any]:
        return {"vehicle_id": self.vehicle_id, "seq": self.seq, "stamp_ns": self.stamp_ns,
                "attack_class": self.attack_class, "verdicts": [v.to_body() for v in self.verdicts],
                "unsafe_region": [u.to_body() for u in self.unsafe_region],
                "neighbours_used": list(self.neighbours_used),
                "neighbours_missing": list(self.neighbours_missing),
                "disagreement": self.disagreement, "stage_ms": dict(self.stage_ms)}

    @classmethod
    def from_body(cls, r: Reader) -> "FdiiReport":
        return cls(_vid(r), r.int("seq", 0, 2**63 - 1), r.int("stamp_ns", 0, 2**63 - 1),
                   r.str("attack_class", ATTACK_CLASSES), tuple(r.list("verdicts", Verdict.from_body)),
                   tuple(r.list("unsafe_region", UnsafePolygon.from_body)),
                   tuple(r.str_list("neighbours_used", 64)), tuple(r.str_list("neighbours_missing", 64)),
                   r.bool("disagreement"), r.float_map("stage_ms"))
